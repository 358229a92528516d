"""GNSS as the CARLA leaderboard reports it: the earth radius of CARLA's geo projection, the harness's noise,
and that noise in metres."""

from __future__ import annotations

import math

#: CARLA's geo projection (``carla::geom::GeoLocation``) radius.
EARTH_RADIUS_M = 6378137.0
#: The leaderboard's GNSS noise (``agent_wrapper``: ``noise_lat_stddev`` = ``noise_lon_stddev`` =
#: ``noise_alt_stddev`` = 5e-6, biases 0): white Gaussian noise, degrees on latitude / longitude.
GNSS_NOISE_STD_DEG = 5e-6
#: The leaderboard's geo-reference when a map names none (``_get_latlon_ref``), the embedded world's.
DEFAULT_LAT_REF_DEG = 42.0


def gnss_noise_std_m(std_deg: float, lat_ref_deg: float = DEFAULT_LAT_REF_DEG) -> tuple[float, float]:
    """σ in degrees on latitude and longitude -> (north, east) σ in metres near the geo-reference.

    CARLA maps longitude to x linearly with ``R cos(lat_ref)`` and latitude to y by a Mercator scaled by the
    same cosine, whose slope at the reference latitude is ``R``: at 42 N, 5e-6 deg is 0.557 m north-south and
    0.414 m east-west.
    """
    north = math.radians(std_deg) * EARTH_RADIUS_M
    return north, north * math.cos(math.radians(lat_ref_deg))
