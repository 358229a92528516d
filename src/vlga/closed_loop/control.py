"""The control object the leaderboard applies: ``carla.VehicleControl``, or a look-alike without CARLA."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class VehicleControl:
    """Same fields and defaults as ``carla.VehicleControl``; used when the ``carla`` package is absent."""

    throttle: float = 0.0
    steer: float = 0.0
    brake: float = 0.0
    hand_brake: bool = False
    reverse: bool = False
    manual_gear_shift: bool = False
    gear: int = 0


def make_control(steer: float, throttle: float, brake: float) -> Any:
    """A ``carla.VehicleControl`` when CARLA is importable, else ``VehicleControl``; values as given."""
    try:
        import carla
    except ImportError:
        return VehicleControl(throttle=float(throttle), steer=float(steer), brake=float(brake))
    return carla.VehicleControl(throttle=float(throttle), steer=float(steer), brake=float(brake))
