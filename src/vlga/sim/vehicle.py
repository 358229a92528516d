"""The simulated ego: a kinematic bicycle driven by ``carla.VehicleControl``-shaped commands.

State at the rear axle (the synthetic ego frame's origin) in the world frame of `vlga.data.synth` (x east,
y north, yaw counter-clockwise). Commands use CARLA's ranges and signs: ``steer`` in [-1, 1], positive
right; ``throttle`` and ``brake`` in [0, 1]; ``hand_brake`` brakes fully. ``reverse`` is not modelled: the
speed never drops below 0. Out-of-range commands are clipped, as CARLA clips them.

Each command reaches its actuator through a first-order lag (``steer_lag_s``, ``pedal_lag_s``). Then
front-wheel angle = steer x ``max_steer_deg`` (CARLA's Lincoln MKZ turns its front wheels 70 deg), and
longitudinal acceleration = throttle x ``max_accel_mps2`` - brake x ``max_brake_mps2`` - rolling resistance
- aerodynamic drag. Over one step the pose moves along the arc of constant curvature tan(angle) / wheelbase
at the step's mean speed, so constant commands trace an exact circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vlga.conventions.bev import EGO_CENTRE_AHEAD_M, EGO_LENGTH_M, EGO_WIDTH_M
from vlga.data.synth.rig import LIDAR_TRANSLATION_M


@dataclass(frozen=True)
class VehicleParams:
    """Limits and geometry. The collision box is ST-P3's ego box around the synthetic rig's LiDAR, the box
    the open-loop collision metric uses, so its centre is ``centre_ahead_m`` ahead of the rear axle."""

    wheelbase_m: float = 2.875
    max_steer_deg: float = 70.0
    max_accel_mps2: float = 4.0
    max_brake_mps2: float = 8.0
    rolling_mps2: float = 0.1
    #: Aerodynamic drag, m/s^2 per (m/s)^2.
    drag_per_m: float = 0.003
    steer_lag_s: float = 0.1
    pedal_lag_s: float = 0.2
    length_m: float = EGO_LENGTH_M
    width_m: float = EGO_WIDTH_M
    centre_ahead_m: float = LIDAR_TRANSLATION_M[0] + EGO_CENTRE_AHEAD_M


@dataclass(frozen=True)
class VehicleState:
    """Pose (m, rad), speed (m/s), the lagged actuators (CARLA units) and the last step's accelerations."""

    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float
    steer: float = 0.0
    throttle: float = 0.0
    brake: float = 0.0
    #: Longitudinal and lateral (left positive) acceleration, yaw rate (CCW), over the last step.
    accel_mps2: float = 0.0
    lateral_accel_mps2: float = 0.0
    yaw_rate_rps: float = 0.0

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


def _command(control: Any, name: str, low: float, high: float) -> float:
    value = float(getattr(control, name))
    if not math.isfinite(value):
        raise ValueError(f"control.{name} is {value}; the agent must return finite commands")
    return min(max(value, low), high)


def _lag(current: float, command: float, tau_s: float, dt_s: float) -> float:
    return command if tau_s <= 0 else current + (command - current) * (1.0 - math.exp(-dt_s / tau_s))


def step(params: VehicleParams, state: VehicleState, control: Any, dt_s: float) -> VehicleState:
    """The state ``dt_s`` seconds after applying ``control`` (any object with CARLA's control fields)."""
    steer_cmd = _command(control, "steer", -1.0, 1.0)
    throttle_cmd = _command(control, "throttle", 0.0, 1.0)
    brake_cmd = 1.0 if bool(getattr(control, "hand_brake", False)) else _command(control, "brake", 0.0, 1.0)
    steer = _lag(state.steer, steer_cmd, params.steer_lag_s, dt_s)
    throttle = _lag(state.throttle, throttle_cmd, params.pedal_lag_s, dt_s)
    brake = _lag(state.brake, brake_cmd, params.pedal_lag_s, dt_s)

    v0 = state.speed_mps
    resistance = params.rolling_mps2 + params.drag_per_m * v0**2 if v0 > 0 else 0.0
    accel = throttle * params.max_accel_mps2 - brake * params.max_brake_mps2 - resistance
    v1 = v0 + accel * dt_s
    if v1 < 0.0:  # stops within the step: it covers the braking distance, then stands
        distance, v1 = (v0 * v0 / (-2.0 * accel) if accel < 0 else 0.0), 0.0
    else:
        distance = 0.5 * (v0 + v1) * dt_s
    # CARLA's positive steer turns right: clockwise, a negative yaw rate in this frame.
    curvature = -math.tan(math.radians(steer * params.max_steer_deg)) / params.wheelbase_m
    heading_change = curvature * distance
    yaw = state.yaw_rad
    if abs(heading_change) > 1e-12:
        x = state.x_m + (math.sin(yaw + heading_change) - math.sin(yaw)) / curvature
        y = state.y_m + (math.cos(yaw) - math.cos(yaw + heading_change)) / curvature
    else:
        x, y = state.x_m + distance * math.cos(yaw), state.y_m + distance * math.sin(yaw)
    mean_speed = distance / dt_s
    return VehicleState(x, y, yaw + heading_change, v1, steer, throttle, brake, (v1 - v0) / dt_s,
                        mean_speed * mean_speed * curvature, heading_change / dt_s)


def stopped(state: VehicleState) -> VehicleState:
    """``state`` brought to rest where it is (a crash in a kinematic world: no impulse, no rebound)."""
    return replace(state, speed_mps=0.0, accel_mps2=0.0, lateral_accel_mps2=0.0, yaw_rate_rps=0.0)


def box_corners(params: VehicleParams, state: VehicleState) -> np.ndarray:
    """(4, 2) world corners of the ego's collision box."""
    c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
    centre = state.xy + params.centre_ahead_m * np.array([c, s])
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [params.length_m / 2, params.width_m / 2]
    return centre + half @ np.array([[c, s], [-s, c]])
