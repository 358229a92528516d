"""The sensor rigs an agent can request, in the leaderboard's terms (CARLA ego frame: x forward, y right).

``bench2drive`` is the rig the Bench2Drive dataset was recorded with (1600 x 900 cameras). ``synth`` is the
embedded synthetic world's rig (`vlga.data.synth.rig`, at the demo set's native image size), so a policy
trained on the demo data sees in `vlga.sim` what it saw in training. Each rig's LiDAR mount is the origin of
the vlga LIDAR frame every trajectory is expressed in (x right, y forward), where the agent also puts its
GNSS and IMU.
"""

from __future__ import annotations

from dataclasses import dataclass

from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive.rig import B2D_CAMERAS, B2D_LIDAR, CameraSpec, Mount
from vlga.data.synth.rig import CAMERA_MOUNTS, HORIZONTAL_FOV_DEG, LIDAR_TRANSLATION_M
from vlga.data.synth.writer import SynthConfig


@dataclass(frozen=True)
class Rig:
    """Six cameras (vlga camera name -> spec, in ``CAMERAS`` order) and the LiDAR mount."""

    cameras: dict[str, CameraSpec]
    lidar: Mount


def _synth_rig() -> Rig:
    """The synthetic rig, converted from its right-handed ego frame (y left, yaw counter-clockwise)."""
    h, w = SynthConfig().image_hw
    cameras = {}
    for name in CAMERAS:
        yaw_deg, (x, y, z), _ = CAMERA_MOUNTS[name]
        cameras[name] = CameraSpec(Mount(x, -y, z, -yaw_deg), HORIZONTAL_FOV_DEG, width=w, height=h)
    # The synthetic LIDAR_TOP is yawed -90 deg so that its x points right: the vlga frame of a CARLA
    # LiDAR mounted with yaw 0.
    x, y, z = LIDAR_TRANSLATION_M
    return Rig(cameras, Mount(x, -y, z))


RIGS: dict[str, Rig] = {"bench2drive": Rig(dict(B2D_CAMERAS), B2D_LIDAR), "synth": _synth_rig()}
