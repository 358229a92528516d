"""Vectorised ray casting against the ground plane z = 0 and yaw-rotated boxes (slab test, box axes)."""

from __future__ import annotations

import numpy as np

GROUND = -1
MISS = -2


def raycast(
    origin: np.ndarray,
    dirs: np.ndarray,
    centres: np.ndarray,
    sizes_wlh: np.ndarray,
    yaws: np.ndarray,
    max_range_m: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One origin (3,), unit rays (N, 3), boxes (B, 3)/(B, 3)/(B,) -> hit distance (N,) and hit id (N,).

    Hit id: box index, GROUND, or MISS (distance inf) when nothing lies within ``max_range_m``.
    """
    dist = np.full(len(dirs), np.inf)
    hit = np.full(len(dirs), MISS, dtype=np.int64)
    down = dirs[:, 2] < -1e-9
    t_ground = np.where(down, -origin[2] / np.where(down, dirs[:, 2], -1.0), np.inf)
    ground = t_ground <= max_range_m
    dist[ground], hit[ground] = t_ground[ground], GROUND
    for b in range(len(centres)):
        cos, sin = np.cos(yaws[b]), np.sin(yaws[b])
        rel = origin - centres[b]
        # Box axes: x along length, y along width, z up.
        o_local = np.array([cos * rel[0] + sin * rel[1], -sin * rel[0] + cos * rel[1], rel[2]])
        d_local = np.stack(
            [cos * dirs[:, 0] + sin * dirs[:, 1], -sin * dirs[:, 0] + cos * dirs[:, 1], dirs[:, 2]], axis=1
        )
        half = np.array([sizes_wlh[b, 1], sizes_wlh[b, 0], sizes_wlh[b, 2]]) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d_local
            t0 = (-half - o_local) * inv
            t1 = (half - o_local) * inv
        t_near = np.nanmax(np.minimum(t0, t1), axis=1)
        t_far = np.nanmin(np.maximum(t0, t1), axis=1)
        enter = (t_near <= t_far) & (t_near > 0) & (t_near < dist) & (t_near <= max_range_m)
        dist[enter], hit[enter] = t_near[enter], b
    return dist, hit


def points_in_boxes(
    points: np.ndarray, centres: np.ndarray, sizes_wlh: np.ndarray, yaws: np.ndarray
) -> np.ndarray:
    """(N, 3) points, B boxes -> (B,) number of points inside each box."""
    counts = np.zeros(len(centres), dtype=np.int64)
    for b in range(len(centres)):
        rel = points - centres[b]
        cos, sin = np.cos(yaws[b]), np.sin(yaws[b])
        along = cos * rel[:, 0] + sin * rel[:, 1]
        across = -sin * rel[:, 0] + cos * rel[:, 1]
        inside = (
            (np.abs(along) <= sizes_wlh[b, 1] / 2 + 1e-6)
            & (np.abs(across) <= sizes_wlh[b, 0] / 2 + 1e-6)
            & (np.abs(rel[:, 2]) <= sizes_wlh[b, 2] / 2 + 1e-6)
        )
        counts[b] = int(inside.sum())
    return counts
