"""Navigation: occupancy map from collision geometry, geodesic distances, oracle planner, T-N spawns."""
