"""Waypoints -> steer / throttle / brake with a lateral and a longitudinal PID, as the Bench2Drive
UniAD/VAD agents do it.

Lateral: aim at one waypoint, picked by ``aim_rule``; its bearing, normalised to [-1, 1] by 90 degrees and
positive to the right (CARLA's steer sign), is the turn controller's error. ``segment_midpoint`` (default,
the zoo's ``PIDController``): of the segments between consecutive waypoints, the one whose midpoint is
nearest ``aim_dist_m`` from the ego (the first on a tie), and its near end. ``nearest_waypoint``: the
waypoint nearest ``aim_dist_m``; on a curve it is about one waypoint farther out, so it steers harder.
The route target's bearing replaces it when it asks for less steering, or when it disagrees with the
direction of the trajectory's last segment by more than ``angle_thresh`` and is closer than
``dist_thresh_m`` (a turn the trajectory has not started yet).
Longitudinal: the desired speed is the mean speed along the trajectory; brake when it is below
``brake_speed_mps`` or the ego is more than ``brake_ratio`` times faster; otherwise the speed controller
acts on the speed shortfall clipped to [0, ``clip_delta_mps``]. ``max_speed_mps`` cuts the throttle above
that measured speed: the zoo's UniAD agent uses 5.0, its VAD agent none (None, the default).

Default gains are the Bench2Drive UniAD/VAD agents' (turn 0.75/0.75/0.3, speed 5.0/0.5/1.0, 40-step
windows), tuned for CARLA's 20 Hz control loop.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PIDGains:
    """P, I, D gains; the integral is the mean error over the last ``window`` steps."""

    kp: float
    ki: float
    kd: float
    window: int = 40


@dataclass(frozen=True)
class ControllerConfig:
    """Controller settings (speeds m/s, distances m, angles as bearing / 90 deg)."""

    turn: PIDGains = field(default_factory=lambda: PIDGains(0.75, 0.75, 0.3))
    speed: PIDGains = field(default_factory=lambda: PIDGains(5.0, 0.5, 1.0))
    waypoint_dt_s: float = 0.5
    aim_rule: str = "segment_midpoint"
    aim_dist_m: float = 4.0
    angle_thresh: float = 0.3
    dist_thresh_m: float = 10.0
    brake_speed_mps: float = 0.4
    brake_ratio: float = 1.1
    clip_delta_mps: float = 0.25
    max_throttle: float = 0.75
    max_speed_mps: float | None = None


AIM_RULES = ("segment_midpoint", "nearest_waypoint")


class PID:
    """Discrete PID over a sliding window of errors (starts from a window of zeros)."""

    def __init__(self, gains: PIDGains) -> None:
        self.gains = gains
        self._errors: deque[float] = deque([0.0] * gains.window, maxlen=gains.window)

    def step(self, error: float) -> float:
        self._errors.append(float(error))
        integral = float(np.mean(self._errors))
        derivative = self._errors[-1] - self._errors[-2] if len(self._errors) >= 2 else 0.0
        return self.gains.kp * error + self.gains.ki * integral + self.gains.kd * derivative


@dataclass(frozen=True)
class ControlOutput:
    """Commands in CARLA ranges (steer [-1, 1], throttle [0, max_throttle], brake 0/1) and their inputs."""

    steer: float
    throttle: float
    brake: float
    desired_speed_mps: float
    aim: np.ndarray
    used_target: bool


def bearing(point_xy: np.ndarray) -> float:
    """Direction of a vlga-frame point (x right, y forward) from straight ahead, / 90 deg, right positive."""
    return math.atan2(float(point_xy[0]), float(point_xy[1])) / (math.pi / 2.0)


class TrajectoryController:
    """Stateful (the PIDs keep their windows): call ``step`` once per control tick."""

    def __init__(self, cfg: ControllerConfig = ControllerConfig()) -> None:
        if cfg.aim_rule not in AIM_RULES:
            raise ValueError(f"aim_rule: '{cfg.aim_rule}' is not one of {', '.join(AIM_RULES)}")
        self.cfg = cfg
        self.turn = PID(cfg.turn)
        self.speed = PID(cfg.speed)

    def step(self, waypoints: np.ndarray, speed_mps: float, target_xy: np.ndarray) -> ControlOutput:
        """(T >= 2, 2) waypoints and route target in the vlga frame, measured speed -> control."""
        wp = np.asarray(waypoints, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[0] < 2 or wp.shape[1] != 2 or not np.isfinite(wp).all():
            raise ValueError(f"waypoints must be finite (T >= 2, 2), got shape {wp.shape}")
        cfg = self.cfg
        desired = float(np.linalg.norm(np.diff(wp, axis=0), axis=1).mean() / cfg.waypoint_dt_s)
        aim = self._aim(wp)
        angle, angle_last, angle_target = bearing(aim), bearing(wp[-1] - wp[-2]), bearing(target_xy)
        use_target = abs(angle_target) < abs(angle) or (
            abs(angle_target - angle_last) > cfg.angle_thresh and float(target_xy[1]) < cfg.dist_thresh_m)
        steer = float(np.clip(self.turn.step(angle_target if use_target else angle), -1.0, 1.0))

        speed = float(speed_mps)
        brake = desired < cfg.brake_speed_mps or speed > cfg.brake_ratio * desired
        delta = float(np.clip(desired - speed, 0.0, cfg.clip_delta_mps))
        throttle = float(np.clip(self.speed.step(delta), 0.0, cfg.max_throttle))
        if brake or (cfg.max_speed_mps is not None and speed > cfg.max_speed_mps):
            throttle = 0.0
        return ControlOutput(steer, throttle, 1.0 if brake else 0.0, desired, aim, use_target)

    def _aim(self, wp: np.ndarray) -> np.ndarray:
        """The waypoint the turn controller aims at, by ``aim_rule``."""
        if self.cfg.aim_rule == "nearest_waypoint":
            return wp[int(np.argmin(np.abs(np.linalg.norm(wp, axis=1) - self.cfg.aim_dist_m)))]
        midpoints = (wp[1:] + wp[:-1]) / 2.0
        return wp[int(np.argmin(np.abs(np.linalg.norm(midpoints, axis=1) - self.cfg.aim_dist_m)))]
