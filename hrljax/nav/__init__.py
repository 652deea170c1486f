"""Map-based navigation: occupancy mapping (`mapping`), global planners (Dijkstra, A*: `planners`), the DWA local planner (`dwa`)."""
