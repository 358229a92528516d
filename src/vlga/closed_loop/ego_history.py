"""The ego's recent poses, giving the past waypoints the model expects at -2.0, -1.5, -1.0, -0.5 s, from
GNSS fixes or from dead reckoning (`DeadReckoning`)."""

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


class DeadReckoning:
    """The GNSS mount's path from the speedometer and the compass alone (world-aligned axes, m).

    The harness adds noise to GNSS (σ = 5e-6 degrees, about 0.56 m per axis) but not to the speedometer
    or the compass, while training reads exact poses; integrating the measured motion gives past waypoints
    that mean what they meant in training. The speedometer reads the actor origin's forward speed, so the
    origin is integrated (trapezoid rule on the velocity) and the mount, ``mount_forward_m`` ahead of it
    on the heading (negative behind), is placed from it. The path's origin is arbitrary; only differences
    are used.
    """

    def __init__(self, mount_forward_m: float) -> None:
        self.mount_forward_m = mount_forward_m
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None  # time s, origin xy, velocity xy

    def update(self, t_s: float, speed_mps: float, yaw_rad: float) -> np.ndarray:
        """Advance to ``t_s`` with this tick's speed (m/s) and CARLA yaw (rad) -> (2,) mount xy."""
        heading = np.array([np.cos(yaw_rad), np.sin(yaw_rad)])
        velocity = float(speed_mps) * heading
        if self._last is None:
            origin = np.zeros(2)
        else:
            t0, origin0, velocity0 = self._last
            origin = origin0 + (float(t_s) - t0) * 0.5 * (velocity0 + velocity)
        self._last = (float(t_s), origin, velocity)
        return origin + self.mount_forward_m * heading
