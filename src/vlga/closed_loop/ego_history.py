"""The ego's recent poses, giving the past waypoints the model expects at -2.0, -1.5, -1.0, -0.5 s."""

from __future__ import annotations

from collections import deque

import numpy as np

from vlga.closed_loop.geo import world_to_vlga

PAST_OFFSETS_S = (2.0, 1.5, 1.0, 0.5)
#: A stored pose counts for an offset when it is this close in time (half of CARLA's 0.05 s tick, plus slack).
MATCH_TOLERANCE_S = 0.03


class EgoHistory:
    """Poses (time s, CARLA world xy m) of the last few seconds."""

    def __init__(self, horizon_s: float = max(PAST_OFFSETS_S) + 0.5) -> None:
        self.horizon_s = horizon_s
        self._poses: deque[tuple[float, np.ndarray]] = deque()

    def add(self, t_s: float, xy: np.ndarray) -> None:
        self._poses.append((float(t_s), np.asarray(xy, dtype=np.float64).copy()))
        while self._poses and self._poses[0][0] < t_s - self.horizon_s:
            self._poses.popleft()

    def past_waypoints(self, t_s: float, ego_xy: np.ndarray, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
        """(4, 2) float32 past positions in the current vlga frame and (4,) bool validity."""
        traj = np.zeros((len(PAST_OFFSETS_S), 2), dtype=np.float32)
        mask = np.zeros(len(PAST_OFFSETS_S), dtype=bool)
        if not self._poses:
            return traj, mask
        times = np.array([p[0] for p in self._poses])
        for i, offset in enumerate(PAST_OFFSETS_S):
            j = int(np.argmin(np.abs(times - (t_s - offset))))
            if abs(times[j] - (t_s - offset)) <= MATCH_TOLERANCE_S:
                traj[i] = world_to_vlga(self._poses[j][1], ego_xy, yaw_rad)
                mask[i] = True
        return traj, mask
