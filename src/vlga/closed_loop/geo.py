"""Where the ego is: GNSS -> CARLA world metres, compass -> heading, world points -> the vlga LIDAR frame.

CARLA places each town on a transverse-Mercator-like sphere projection around a geo-reference
(``lat_ref``, ``lon_ref``) that the agent is not told. The route comes with both GNSS and world
coordinates of the same points, so one pair pins the reference down (``GeoReference.from_pair``) and GNSS
readings then convert to world metres exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vlga.conventions.gnss import EARTH_RADIUS_M

_FIXED_POINT_ITERATIONS = 20


def _merc(lat_deg: float) -> float:
    return math.log(math.tan((90.0 + lat_deg) * math.pi / 360.0))


@dataclass(frozen=True)
class GeoReference:
    """CARLA's map geo-reference, degrees."""

    lat_ref: float
    lon_ref: float

    @classmethod
    def from_pair(cls, x: float, y: float, lat: float, lon: float) -> GeoReference:
        """The reference under which world (x, y) metres read as (lat, lon) degrees.

        The latitude equation ``merc(lat_ref) = merc(lat) + y / (R cos lat_ref)`` depends on ``lat_ref`` only
        through the cosine, so fixed-point iteration from ``lat`` converges to float precision in a few steps.
        """
        lat_ref = lat
        for _ in range(_FIXED_POINT_ITERATIONS):
            rhs = _merc(lat) + y / (EARTH_RADIUS_M * math.cos(math.radians(lat_ref)))
            lat_ref = 360.0 / math.pi * math.atan(math.exp(rhs)) - 90.0
        scale = math.cos(math.radians(lat_ref))
        return cls(lat_ref, lon - x * 180.0 / (math.pi * EARTH_RADIUS_M * scale))

    def to_xy(self, lat: float, lon: float) -> np.ndarray:
        """GNSS degrees -> (2,) CARLA world x, y metres."""
        scale = math.cos(math.radians(self.lat_ref))
        x = (lon - self.lon_ref) * math.pi * EARTH_RADIUS_M * scale / 180.0
        y = scale * EARTH_RADIUS_M * (_merc(self.lat_ref) - _merc(lat))
        return np.array([x, y])

    def to_gnss(self, x: float, y: float) -> tuple[float, float]:
        """CARLA world x, y metres -> (lat, lon) degrees, as CARLA's GNSS sensor reports them."""
        scale = math.cos(math.radians(self.lat_ref))
        lon = self.lon_ref + x * 180.0 / (math.pi * EARTH_RADIUS_M * scale)
        lat = 360.0 / math.pi * math.atan(math.exp(_merc(self.lat_ref) - y / (EARTH_RADIUS_M * scale))) - 90.0
        return lat, lon


def compass_to_yaw(compass_rad: float) -> float:
    """IMU compass (0 = north = CARLA -y, clockwise) -> CARLA yaw in radians (0 = +x, clockwise)."""
    return compass_rad - math.pi / 2.0


def world_to_vlga(points_xy: np.ndarray, ego_xy: np.ndarray, yaw_rad: float) -> np.ndarray:
    """(..., 2) CARLA world points -> (..., 2) vlga LIDAR frame (x right, y forward) of an ego at ego_xy."""
    d = np.asarray(points_xy, dtype=np.float64) - np.asarray(ego_xy, dtype=np.float64)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    forward = d[..., 0] * c + d[..., 1] * s
    right = -d[..., 0] * s + d[..., 1] * c
    return np.stack([right, forward], axis=-1)
