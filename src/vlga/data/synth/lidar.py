"""The synthetic LIDAR_TOP: its rays, and one reading of a scene (what the writer stores, what `vlga.sim`'s
privileged GT pointmap re-casts in closed loop)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlga.data.synth.raycast import GROUND, MISS, raycast
from vlga.data.synth.rig import lidar_to_ego
from vlga.data.synth.world import Scenario

#: Boxes whose centre lies this far past the range are skipped: no part of them can be hit.
_BOX_MARGIN_M = 10.0


@dataclass(frozen=True)
class LidarSweep:
    """One reading: the hit rays' points (N, 3) float64 m in the sensor frame, what each hit (N,)
    (``raycast.GROUND``, or a box), their rings (N,), and the sensor -> world pose (4, 4) it was taken from."""

    xyz: np.ndarray
    hit: np.ndarray
    ring: np.ndarray
    sensor_to_world: np.ndarray

    def pcd(self) -> np.ndarray:
        """(N, 5) float32 x, y, z, intensity (8 ground, 45 box), ring: the ``.pcd.bin`` the writer stores."""
        intensity = np.where(self.hit == GROUND, 8.0, 45.0)
        return np.concatenate([self.xyz, intensity[:, None], self.ring[:, None]], axis=1).astype(np.float32)


class SynthLidar:
    """``beams`` rings from -25 to +5 deg elevation, ``azimuths`` rays each over the full turn, reaching
    ``range_m`` (SynthConfig's ``lidar_beams``, ``lidar_azimuths``, ``lidar_range_m``)."""

    def __init__(self, beams: int, azimuths: int, range_m: float) -> None:
        elevation = np.radians(np.linspace(-25.0, 5.0, beams))
        azimuth = np.linspace(-np.pi, np.pi, azimuths, endpoint=False)
        el, az = np.meshgrid(elevation, azimuth, indexing="ij")
        #: Unit rays (R, 3) in the LiDAR frame and their ring index (R,).
        self.rays = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
        self.ring = np.repeat(np.arange(beams), azimuths).astype(np.float32)
        self.range_m = float(range_m)

    def sweep(self, scenario: Scenario, t_s: float, ego_to_world: np.ndarray) -> LidarSweep:
        """The scene's ground and agents at ``t_s`` seen from the LIDAR_TOP of an ego at ``ego_to_world``."""
        sensor = ego_to_world @ lidar_to_ego()
        centres, sizes, yaws = scenario.agent_boxes(t_s)
        close = np.linalg.norm(centres[:, :2] - sensor[:2, 3], axis=1) < self.range_m + _BOX_MARGIN_M
        dist, hit = raycast(sensor[:3, 3], self.rays @ sensor[:3, :3].T, centres[close], sizes[close], yaws[close],
                            self.range_m)
        keep = hit != MISS
        return LidarSweep(self.rays[keep] * dist[keep, None], hit[keep], self.ring[keep], sensor)
