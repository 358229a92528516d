"""Bench2Drive's Efficiency and Comfortness, as ``tools/efficiency_smoothness_benchmark.py`` computes them.

That script is the same from its first version (087f74f, Aug 2024) to Release 0.0.4. Where it stops with
an error (a message without a percentage, a route whose percentages are all dropped, no route with any)
the value is skipped here, or None.

Efficiency (%) reads the result records: each ``min_speed_infractions`` message carries the ego's speed as
a percentage of the surrounding traffic's; a route's value is the mean of its percentages (values above
1000 % are dropped as glitches), and Efficiency is the mean over routes that have any.

Comfortness (%) reads ``<metric_dir>/<save_name>/metric_info.json`` per route: frame -> the ego's world
``acceleration``, ``angular_velocity`` (z used), ``forward_vector`` and ``right_vector`` at 10 Hz, in the
file's order. A route is cut into 20-frame segments (a trailing partial one is ignored; a route of at most
20 frames is one segment); a segment is comfortable when every smoothed signal stays strictly inside
nuPlan's comfort bounds below; the route's score is its comfortable fraction and Comfortness the mean
over routes.
Smoothing is a Savitzky-Golay filter (window 7 or the segment length, order 2). As in the official
script, the "yaw acceleration" is the smoothed yaw *rate* (no derivative is taken), so it is bounded
by 1.93 as well as by 0.95; reproducing that keeps the numbers comparable with published ones.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from vlga.closed_loop.records import ResultError, RouteRecord, read_json

MAX_LON_ACCEL, MIN_LON_ACCEL = 2.40, -4.05  # m/s^2
MAX_ABS_LAT_ACCEL = 4.89  # m/s^2
MAX_ABS_JERK = 8.37  # m/s^3, of the acceleration magnitude
MAX_ABS_LON_JERK = 4.13  # m/s^3
MAX_ABS_YAW_ACCEL = 1.93
MAX_ABS_YAW_RATE = 0.95
SEGMENT_FRAMES = 20
FRAME_DT_S = 0.1
SAVGOL_WINDOW, SAVGOL_ORDER = 7, 2
MAX_EFFICIENCY_PERCENT = 1000.0
_PERCENT = re.compile(r"\b\d+\.?\d*%")


def route_efficiency(record: RouteRecord) -> float | None:
    """Mean speed percentage of a route's minimum-speed messages; None when it has none."""
    values = []
    for message in record.infractions.get("min_speed_infractions", []):
        match = _PERCENT.search(message)
        if match and float(match.group().rstrip("%")) <= MAX_EFFICIENCY_PERCENT:
            values.append(float(match.group().rstrip("%")))
    return sum(values) / len(values) if values else None


def efficiency(records: list[RouteRecord]) -> float | None:
    """Mean of the routes' efficiencies (%), None when no route has a minimum-speed message."""
    values = [v for v in map(route_efficiency, records) if v is not None]
    return sum(values) / len(values) if values else None


def _smooth(x: np.ndarray, deriv: int = 0) -> np.ndarray:
    """Savitzky-Golay along the last (time) axis."""
    window = min(SAVGOL_WINDOW, x.shape[-1])
    if window <= SAVGOL_ORDER:
        raise ValueError(f"segment of {x.shape[-1]} frames is too short for an order-{SAVGOL_ORDER} filter")
    return savgol_filter(x, window_length=window, polyorder=SAVGOL_ORDER, deriv=deriv, delta=FRAME_DT_S, axis=-1)


def _unwrap(angles: np.ndarray) -> np.ndarray:
    """Remove 2 pi jumps between successive samples (last axis)."""
    steps = np.round(np.diff(angles, axis=-1) / (2 * np.pi))
    jumps = np.concatenate([np.zeros_like(angles[..., :1]), np.cumsum(steps, axis=-1)], axis=-1)
    return angles - 2 * np.pi * jumps


def segments_comfortable(accel: np.ndarray, yaw_rate: np.ndarray, forward: np.ndarray,
                         right: np.ndarray) -> np.ndarray:
    """(S, T, 2) world accelerations, (S, T) yaw rates, (S, T, 2) forward / right unit vectors -> (S,) bool.

    Each segment is filtered on its own, as the official script does; batching only saves calls.
    """
    lon = _smooth(np.einsum("stj,stj->st", accel, forward))
    lat = _smooth(np.einsum("stj,stj->st", accel, right))
    magnitude = _smooth(np.hypot(accel[..., 0], accel[..., 1]))
    rate = _smooth(_unwrap(yaw_rate))
    checks = [
        (lon, MIN_LON_ACCEL, MAX_LON_ACCEL),
        (lat, -MAX_ABS_LAT_ACCEL, MAX_ABS_LAT_ACCEL),
        (_smooth(magnitude, deriv=1), -MAX_ABS_JERK, MAX_ABS_JERK),
        (_smooth(lon, deriv=1), -MAX_ABS_LON_JERK, MAX_ABS_LON_JERK),
        (rate, -MAX_ABS_YAW_ACCEL, MAX_ABS_YAW_ACCEL),
        (rate, -MAX_ABS_YAW_RATE, MAX_ABS_YAW_RATE),
    ]
    return np.all([((x > lo) & (x < hi)).all(axis=-1) for x, lo, hi in checks], axis=0)


def route_comfort(metric_info: Path) -> float:
    """Comfortable fraction of a route's 20-frame segments, from its ``metric_info.json``."""
    data = read_json(metric_info)
    if not isinstance(data, dict) or not data:
        raise ResultError(f"{metric_info}: expected a non-empty object frame -> ego state")
    frames = list(data.values())  # the file's order, as the official script reads it
    try:
        accel = np.array([f["acceleration"][:2] for f in frames], dtype=np.float64)
        yaw_rate = np.array([f["angular_velocity"][2] for f in frames], dtype=np.float64)
        forward = np.array([f["forward_vector"][:2] for f in frames], dtype=np.float64)
        right = np.array([f["right_vector"][:2] for f in frames], dtype=np.float64)
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ResultError(f"{metric_info}: malformed frame entry ({type(exc).__name__}: {exc})") from None
    length = min(len(frames), SEGMENT_FRAMES)
    usable = len(frames) // length * length  # a trailing partial segment is ignored
    segments = [x[:usable].reshape(-1, length, *x.shape[1:]) for x in (accel, yaw_rate, forward, right)]
    try:
        ok = segments_comfortable(*segments)
    except ValueError as exc:
        raise ResultError(f"{metric_info}: {exc}") from None
    return float(ok.mean())


def comfortness(records: list[RouteRecord], metric_dir: Path) -> float:
    """Mean route comfort over all records (fraction in [0, 1])."""
    scores = []
    for record in records:
        if not record.save_name:
            raise ResultError(f"record {record.route_id}: no 'save_name' to find its metric_info.json by")
        scores.append(route_comfort(metric_dir / record.save_name / "metric_info.json"))
    return sum(scores) / len(scores) if scores else 0.0
