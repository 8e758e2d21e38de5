"""Routing on the map the robot knows (the walls, as a building's floor plan is known): A* with
string pulling (:mod:`.astar`), the carrot the local planners chase (:mod:`.carrot`), and the
episode's :class:`~.route.Route` with SPL's shortest path (:mod:`.route`)."""
