"""The constant-velocity agent: VLGAAgent's loop with a plan that holds the measured velocity."""

import numpy as np
import pytest
from test_agent import AHEAD, _input, set_route

from vlga.closed_loop.baselines import ConstantVelocityAgent, ConstantVelocityPlanner


def test_constant_velocity_agent_plans_its_speed_without_cameras():
    agent = ConstantVelocityAgent("localhost", 2000)
    agent.setup("")
    assert not any(s["type"].startswith("sensor.camera") for s in agent.sensors())
    set_route(agent, AHEAD)
    data = {k: v for k, v in _input(speed=4.0).items() if not k.startswith("CAM_")}
    control = agent.run_step(data, 0.0)
    np.testing.assert_allclose(agent.planned_trajectory, [[0.0, 2.0 * k] for k in range(1, 7)], atol=1e-6)
    # Planned speed equals measured speed: neither throttle (no shortfall) nor brake.
    assert control.brake == 0.0 and control.throttle == pytest.approx(0.0)


def test_constant_velocity_needs_the_measured_speed():
    with pytest.raises(ValueError, match="ego_status_source: sensors"):
        ConstantVelocityPlanner().plan({}, "none")
