# filled in by the estimation component
