"""The simulated world as the leaderboard presents it: CARLA's left-handed frame, GNSS, route options.

`vlga.sim` works in the synthetic world's frame (x east, y north, z up, yaw counter-clockwise). CARLA's world
frame is left-handed (x east, y south, yaw clockwise in degrees), so everything an agent receives goes
through ``carla_xy`` / ``carla_yaw_deg``. GNSS uses CARLA's default map geo-reference (42 N, 2 E).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from vlga.closed_loop.geo import GeoReference
from vlga.conventions.gnss import DEFAULT_LAT_REF_DEG

GEO_REFERENCE = GeoReference(lat_ref=DEFAULT_LAT_REF_DEG, lon_ref=2.0)
GRAVITY_MPS2 = 9.81


class RoadOption(IntEnum):
    """CARLA's ``agents.navigation.local_planner.RoadOption`` values."""

    VOID = -1
    LEFT = 1
    RIGHT = 2
    STRAIGHT = 3
    LANEFOLLOW = 4
    CHANGELANELEFT = 5
    CHANGELANERIGHT = 6


@dataclass(frozen=True)
class Location:
    x: float
    y: float
    z: float = 0.0


@dataclass(frozen=True)
class Rotation:
    """Degrees, CARLA's convention (yaw clockwise seen from above)."""

    pitch: float = 0.0
    yaw: float = 0.0
    roll: float = 0.0


@dataclass(frozen=True)
class Transform:
    """The part of ``carla.Transform`` a route point needs."""

    location: Location
    rotation: Rotation


def carla_xy(xy: np.ndarray) -> np.ndarray:
    """(..., 2) synthetic-world metres -> CARLA world metres."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.stack([xy[..., 0], -xy[..., 1]], axis=-1)


def carla_yaw_deg(yaw_rad: float) -> float:
    """Counter-clockwise yaw (rad) -> CARLA yaw (deg, clockwise)."""
    return -math.degrees(yaw_rad)


def compass_rad(yaw_rad: float) -> float:
    """Counter-clockwise yaw (rad) -> CARLA's IMU compass: 0 = north, clockwise, in [0, 2 pi)."""
    return (math.pi / 2.0 - yaw_rad) % (2.0 * math.pi)


def gnss(xy: np.ndarray, z_m: float) -> dict[str, float]:
    """Synthetic-world position -> CARLA GNSS reading ``{lat, lon, z}`` (degrees, metres)."""
    x, y = carla_xy(xy)
    lat, lon = GEO_REFERENCE.to_gnss(float(x), float(y))
    return {"lat": lat, "lon": lon, "z": float(z_m)}
