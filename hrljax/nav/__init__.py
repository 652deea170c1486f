"""Map-based navigation: occupancy mapping, global planners (Dijkstra, A*), the DWA local planner."""
