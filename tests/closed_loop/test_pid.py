"""Trajectory controller: hand-computed PID outputs and the brake / target-switch rules."""

import math

import numpy as np
import pytest

from vlga.closed_loop.pid import PID, ControllerConfig, PIDGains, TrajectoryController, bearing

STRAIGHT_10MPS = np.stack([np.zeros(6), 5.0 * np.arange(1, 7)], axis=1)  # 5 m per 0.5 s


def test_window_pid_hand_computed():
    pid = PID(PIDGains(kp=2.0, ki=1.0, kd=0.5, window=4))
    assert pid.step(1.0) == pytest.approx(2.0 + 1.0 * (1.0 / 4) + 0.5 * 1.0)
    assert pid.step(3.0) == pytest.approx(6.0 + 1.0 * (4.0 / 4) + 0.5 * 2.0)


def test_straight_fast_trajectory_accelerates_without_steering():
    ctl = TrajectoryController(ControllerConfig(max_throttle=10.0))
    out = ctl.step(STRAIGHT_10MPS, speed_mps=0.0, target_xy=np.array([0.0, 20.0]))
    assert out.desired_speed_mps == pytest.approx(10.0)
    # Speed shortfall 10 m/s clipped to 0.25: 5 * 0.25 + 0.5 * (0.25 / 40) + 1.0 * (0.25 - 0).
    assert out.throttle == pytest.approx(1.503125)
    assert out.steer == pytest.approx(0.0) and out.brake == 0.0
    assert TrajectoryController().step(STRAIGHT_10MPS, 0.0, np.array([0.0, 20.0])).throttle == 0.75


def test_brake_rules():
    ctl = TrajectoryController()
    stopped = ctl.step(np.zeros((6, 2)), speed_mps=3.0, target_xy=np.array([0.0, 20.0]))
    assert stopped.brake == 1.0 and stopped.throttle == 0.0
    too_fast = TrajectoryController().step(STRAIGHT_10MPS, speed_mps=11.5, target_xy=np.array([0.0, 20.0]))
    assert too_fast.brake == 1.0 and too_fast.throttle == 0.0  # 11.5 > 1.1 * 10
    capped = TrajectoryController(ControllerConfig(max_speed_mps=5.0)).step(STRAIGHT_10MPS, 6.0,
                                                                            np.array([0.0, 20.0]))
    assert capped.brake == 0.0 and capped.throttle == 0.0


def test_steer_follows_aim_point_or_target():
    # Aim: segment midpoints lie 3.35 m and 5.59 m out, so the first segment's near end (1, 2), on the ray
    # of every waypoint here -> bearing atan2(1, 2) / 90 deg, right positive.
    right = np.array([[1.0, 2.0], [2.0, 4.0], [3.0, 6.0], [4.0, 8.0], [5.0, 10.0], [6.0, 12.0]])
    angle = math.atan2(2.0, 4.0) / (math.pi / 2)
    out = TrajectoryController().step(right, 5.0, target_xy=np.array([10.0, 20.0]))
    assert not out.used_target
    assert out.steer == pytest.approx(0.75 * angle + 0.75 * angle / 40 + 0.3 * angle)
    left = TrajectoryController().step(right * [-1.0, 1.0], 5.0, target_xy=np.array([-10.0, 20.0]))
    assert left.steer == pytest.approx(-out.steer)
    # A straight-ahead route target asks for less steering, so it wins.
    assert TrajectoryController().step(right, 5.0, np.array([0.0, 30.0])).used_target


def test_bearing_sign_and_bad_input():
    assert bearing(np.array([1.0, 0.0])) == pytest.approx(1.0)
    assert bearing(np.array([-1.0, 1.0])) == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="waypoints"):
        TrajectoryController().step(np.zeros((1, 2)), 0.0, np.zeros(2))


def zoo_aim(waypoints, aim_dist=4.0):
    """The zoo's PIDController loop, as written there: midpoint of each segment, its first waypoint."""
    best_norm, aim = 1e5, waypoints[0]
    for i in range(len(waypoints) - 1):
        norm = np.linalg.norm((waypoints[i + 1] + waypoints[i]) / 2.0)
        if abs(aim_dist - best_norm) > abs(aim_dist - norm):
            aim, best_norm = waypoints[i], norm
    return aim


# A right-hand curve (radius 8 m, 1.6 m between waypoints): the rules pick different points.
CURVE = np.stack([8.0 * (1 - np.cos(0.2 * np.arange(1, 7))), 8.0 * np.sin(0.2 * np.arange(1, 7))], axis=1)


def test_default_aim_rule_is_the_zoos_segment_midpoint():
    out = TrajectoryController().step(CURVE, 5.0, target_xy=CURVE[-1] * 10)
    np.testing.assert_array_equal(out.aim, zoo_aim(CURVE))
    nearest_rule = TrajectoryController(ControllerConfig(aim_rule="nearest_waypoint"))
    nearest = nearest_rule.step(CURVE, 5.0, CURVE[-1] * 10)
    np.testing.assert_array_equal(nearest.aim, CURVE[np.argmin(np.abs(np.linalg.norm(CURVE, axis=1) - 4.0))])
    assert bearing(nearest.aim) > bearing(out.aim) > 0  # nearest-waypoint aims farther into the curve
    # Equal distance from 4 m for two midpoints: the first one wins, as in the zoo's strict comparison.
    tie = np.stack([np.zeros(6), 2.0 * np.arange(1, 7)], axis=1)  # midpoints 3, 5, 7 ... m: 3 and 5 tie
    tied = TrajectoryController().step(tie, 5.0, np.array([0.0, 20.0]))
    np.testing.assert_array_equal(tied.aim, zoo_aim(tie))


def test_unknown_aim_rule_is_refused():
    message = "aim_rule: 'midpoint' is not one of segment_midpoint, nearest_waypoint"
    with pytest.raises(ValueError, match=message):
        TrajectoryController(ControllerConfig(aim_rule="midpoint"))
