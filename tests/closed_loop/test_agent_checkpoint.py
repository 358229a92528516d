"""The agent drives with a real trained checkpoint: vlga.closed_loop.planner.load_planner behind the CARLA interface."""

import math
import shutil
from pathlib import Path

import pytest
from test_agent import AHEAD, _input, set_route

from vlga.cli import main
from vlga.closed_loop import VLGAAgent
from vlga.closed_loop.control import VehicleControl

# The look-alike control is asserted here; tests/closed_loop/test_control.py covers the real one.
pytestmark = pytest.mark.usefixtures("without_carla")

CONFIGS = Path(__file__).parents[2] / "configs"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    run = tmp_path_factory.mktemp("agent_run")
    shutil.copytree(CONFIGS, run / "configs")
    args = ["fit", "--config", str(run / "configs/geometry_stage.yaml"), "--trainer.max_steps", "1",
            "--trainer.limit_val_batches", "0", "--trainer.enable_progress_bar", "false",
            "--trainer.logger.init_args.save_dir", str(run / "runs")]
    assert main(args) == 0
    return next(run.glob("runs/geometry_stage/version_*/checkpoints/last.ckpt"))


@pytest.mark.parametrize("source", ["sensors", "predicted"])
def test_agent_plans_with_trained_checkpoint(tmp_path, checkpoint, source):
    (tmp_path / "agent.yaml").write_text(f"checkpoint: {checkpoint}\ndevice: cpu\nimage_size: [96, 192]\n"
                                         f"ego_status_source: {source}\ndtype: bfloat16\n")
    agent = VLGAAgent("localhost", 2000)
    agent.setup(str(tmp_path / "agent.yaml"))
    set_route(agent, AHEAD)
    control = agent.run_step(_input(), 0.0)
    assert isinstance(control, VehicleControl)
    for value in (control.throttle, control.steer, control.brake):
        assert math.isfinite(value)
    assert 0.0 <= control.throttle <= 1.0 and -1.0 <= control.steer <= 1.0 and 0.0 <= control.brake <= 1.0
    agent.destroy()
