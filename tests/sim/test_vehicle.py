"""The kinematic bicycle against closed-form motion: circles, first-order lag, braking distance."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from vlga.sim.vehicle import VehicleParams, VehicleState, box_corners, step

FRICTIONLESS = VehicleParams(rolling_mps2=0.0, drag_per_m=0.0)


def control(steer=0.0, throttle=0.0, brake=0.0, hand_brake=False):
    return SimpleNamespace(steer=steer, throttle=throttle, brake=brake, hand_brake=hand_brake)


@pytest.mark.parametrize("steer", [0.08, -0.15])
def test_constant_steer_traces_the_analytic_circle(steer):
    speed, dt = 6.0, 0.05
    state = VehicleState(0.0, 0.0, 0.0, speed, steer=steer)  # actuator already at the command
    angle = math.radians(steer * FRICTIONLESS.max_steer_deg)
    radius = FRICTIONLESS.wheelbase_m / math.tan(angle)  # > 0 for a right turn (CARLA's positive steer)
    for k in range(1, 201):
        state = step(FRICTIONLESS, state, control(steer), dt)
        theta = speed * k * dt / radius
        # Rear axle on the circle of radius L / tan(delta) through the origin, centred on the turn's side.
        np.testing.assert_allclose([state.x_m, state.y_m], [radius * math.sin(theta), -radius * (1 - math.cos(theta))],
                                   atol=1e-9)
        assert state.yaw_rad == pytest.approx(-theta, abs=1e-12)
    assert state.speed_mps == speed
    assert state.lateral_accel_mps2 == pytest.approx(-speed**2 / radius) and state.yaw_rate_rps == pytest.approx(
        -speed / radius)


def test_actuators_follow_a_first_order_lag():
    params = VehicleParams(steer_lag_s=0.2)
    state = VehicleState(0.0, 0.0, 0.0, 0.0)
    for _ in range(4):  # 4 x 0.05 s = one time constant
        state = step(params, state, control(steer=1.0), 0.05)
    assert state.steer == pytest.approx(1.0 - math.exp(-1.0))


def test_full_brake_stops_within_the_analytic_distance_and_never_reverses():
    params = VehicleParams(rolling_mps2=0.0, drag_per_m=0.0, pedal_lag_s=0.0)
    state = VehicleState(0.0, 0.0, 0.0, 10.0)
    for _ in range(100):
        state = step(params, state, control(brake=1.0), 0.05)
    assert state.speed_mps == 0.0
    assert state.x_m == pytest.approx(10.0**2 / (2 * params.max_brake_mps2))
    # The hand brake is a full brake; throttle at rest overcomes rolling resistance only once moving.
    moving = step(params, VehicleState(0, 0, 0, 2.0), control(throttle=1.0, hand_brake=True), 0.05)
    assert moving.speed_mps == pytest.approx(2.0 + (params.max_accel_mps2 - params.max_brake_mps2) * 0.05)


def test_commands_are_clipped_and_non_finite_ones_rejected():
    a = step(FRICTIONLESS, VehicleState(0, 0, 0, 5.0), control(steer=7.0), 0.05)
    b = step(FRICTIONLESS, VehicleState(0, 0, 0, 5.0), control(steer=1.0), 0.05)
    assert (a.x_m, a.y_m, a.yaw_rad) == (b.x_m, b.y_m, b.yaw_rad)
    with pytest.raises(ValueError, match="control.throttle is nan"):
        step(FRICTIONLESS, VehicleState(0, 0, 0, 5.0), control(throttle=float("nan")), 0.05)


def test_collision_box_is_the_st_p3_box_ahead_of_the_rear_axle():
    params = VehicleParams()
    corners = box_corners(params, VehicleState(10.0, 5.0, math.pi / 2, 0.0))  # facing north
    assert corners[:, 1].max() == pytest.approx(5.0 + params.centre_ahead_m + params.length_m / 2)
    assert corners[:, 0].max() - corners[:, 0].min() == pytest.approx(params.width_m)
