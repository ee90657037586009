# filled in by the apps component
