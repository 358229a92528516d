"""Route following: which route point is the current target, and with which command.

Same rule as the route planners of the Bench2Drive baseline agents: among the route points within
``max_distance_m`` of route length ahead, the farthest one already within ``min_distance_m`` of the ego is
reached, and every point up to it is dropped; the target is the point after the reached one.
"""

from __future__ import annotations

import numpy as np


class RouteFollower:
    """Route points (N, 2) CARLA world metres with their CARLA ``RoadOption`` values (N,)."""

    def __init__(self, points_xy: np.ndarray, road_options: list[int], min_distance_m: float = 4.0,
                 max_distance_m: float = 50.0) -> None:
        points = np.asarray(points_xy, dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0 or len(points) != len(road_options):
            raise ValueError(f"route must be (N >= 1, 2) points with N road options, got {points.shape} and "
                             f"{len(road_options)}")
        self.points = points
        self.road_options = [int(r) for r in road_options]
        self.min_distance_m = min_distance_m
        self.max_distance_m = max_distance_m
        self.current = 0

    def step(self, ego_xy: np.ndarray) -> tuple[np.ndarray, int]:
        """Advance along the route for an ego at ``ego_xy`` -> (target (2,) world metres, its RoadOption)."""
        last = len(self.points) - 1
        reached, travelled = self.current, 0.0
        for i in range(self.current + 1, last + 1):
            if travelled > self.max_distance_m:
                break
            travelled += float(np.linalg.norm(self.points[i] - self.points[i - 1]))
            if np.linalg.norm(self.points[i] - ego_xy) <= self.min_distance_m:
                reached = i
        # The last point stays a target until the route ends, so never step onto it as "reached".
        self.current = min(reached, max(last - 1, 0))
        target = min(self.current + 1, last)
        return self.points[target].copy(), self.road_options[target]
