# Tests of safety/: the supervisor, geofence, limits and hover controller.
