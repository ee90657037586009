# filled in by the learning component
