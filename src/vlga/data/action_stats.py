"""Mean and std of per-step ego waypoint deltas over a split (the action expert's normalisation)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def waypoint_deltas(traj_m: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(T, 2) waypoints + (T,) validity -> (K, 2) deltas p_t - p_{t-1} (p_0 = origin), both ends valid."""
    prev = np.concatenate([np.zeros((1, 2), traj_m.dtype), traj_m[:-1]])
    prev_valid = np.concatenate([[True], mask[:-1]])
    return (traj_m - prev)[mask & prev_valid]


def action_stats(trajectories: Iterable[tuple[np.ndarray, np.ndarray]], where: str) -> dict[str, np.ndarray]:
    """(T, 2) future waypoints + (T,) validity per sample -> {"mean": (2,), "std": (2,)} float32 m.

    ``where`` names the data in the error raised when fewer than 2 deltas exist.
    """
    deltas = [waypoint_deltas(traj, mask) for traj, mask in trajectories]
    all_deltas = np.concatenate(deltas) if deltas else np.zeros((0, 2))
    if len(all_deltas) < 2:
        raise ValueError(f"{where}: fewer than 2 future waypoint deltas; cannot normalise actions")
    return {"mean": all_deltas.mean(0).astype(np.float32), "std": all_deltas.std(0).astype(np.float32)}
