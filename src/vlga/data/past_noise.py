"""Train-time GNSS noise on the past trajectory: the past a closed-loop agent builds from GNSS fixes under the
CARLA leaderboard, which perturbs every fix (`vlga.conventions.gnss.GNSS_NOISE_STD_DEG`).

The agent's past waypoint at -k s is ``fix(t - k) - fix(t)`` rotated into the current LIDAR frame, so each
waypoint carries the noise of its own fix minus that of the current one: the four waypoints' errors share the
current fix's term (covariance ``(σn² + σe²) / 2`` between waypoints at a uniform heading, twice that on each
one). The noise is white per fix, σn north and σe east in metres (`gnss_noise_std_m`); a sample does not carry
its compass heading (nuScenes has none), so the north axis is placed at a uniformly drawn angle to the LIDAR
frame, once per sample (the ego turns little in 2 s).
"""

from __future__ import annotations

import math

import torch
from einops import rearrange
from torch.utils.data import get_worker_info

from vlga.conventions.gnss import DEFAULT_LAT_REF_DEG, gnss_noise_std_m


class PastGnssNoise:
    """Per-item transform: ``ego_past_traj`` (P, 2) m, LIDAR frame (x right, y forward) + differenced-GNSS
    noise where ``ego_past_mask`` (P,) is set; everything else passes through unchanged.

    ``std_deg`` per latitude / longitude fix as the harness sets it; ``seed`` starts the transform's own
    generator (offset by the loader worker's id), so the model's random stream is the same with it or without.
    """

    def __init__(self, std_deg: float, lat_ref_deg: float = DEFAULT_LAT_REF_DEG, seed: int = 0) -> None:
        if std_deg <= 0.0:
            raise ValueError(f"PastGnssNoise: std_deg must be > 0, got {std_deg}")
        self.std_deg, self.lat_ref_deg, self.seed = std_deg, lat_ref_deg, seed
        north_m, east_m = gnss_noise_std_m(std_deg, lat_ref_deg)
        self.std_north_east_m = torch.tensor([north_m, east_m], dtype=torch.float64)
        self._generator: torch.Generator | None = None

    def _rng(self) -> torch.Generator:
        if self._generator is None:
            worker = get_worker_info()
            self._generator = torch.Generator().manual_seed(self.seed + (worker.id if worker else 0))
        return self._generator

    def __getstate__(self) -> dict:
        # A loader worker starts its own generator (seed + worker id) rather than a copy of the parent's.
        return {**self.__dict__, "_generator": None}

    def __call__(self, item: dict) -> dict:
        past_m, mask = item["ego_past_traj"], item["ego_past_mask"]
        rng = self._rng()
        fixes_ne_m = self.std_north_east_m * torch.randn(past_m.shape[0] + 1, 2, generator=rng,
                                                         dtype=torch.float64)  # (P + 1, 2): P past fixes, now
        error_ne_m = fixes_ne_m[:-1] - fixes_ne_m[-1]  # (P, 2) past fix minus the current fix
        # LIDAR x (right) and y (forward) in (north, east) components, forward at angle a from north.
        a = float(torch.rand((), generator=rng, dtype=torch.float64)) * 2.0 * math.pi
        c, s = math.cos(a), math.sin(a)
        ne_to_lidar = torch.tensor([[-s, c], [c, s]], dtype=torch.float64)
        error_lidar_m = torch.einsum("lc,pc->pl", ne_to_lidar, error_ne_m)
        noisy_m = past_m.double() + torch.where(rearrange(mask, "p -> p 1"), error_lidar_m, 0.0)
        return {**item, "ego_past_traj": noisy_m.to(past_m.dtype)}
