"""The agent drives with a real trained checkpoint: vlga.closed_loop.planner.load_planner behind the CARLA interface."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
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


#: bf16 autocast against float32 on the same checkpoint, input and noise: at most 0.02 m + 1 % of the largest
#: waypoint (0.17 m at its 14.6 m). Measured here 0.021 m (sensors) and 0.039 m (predicted); over 10 ticks of
#: gpu_paper_scale's dry run 0.085 m. Another noise draw moves the plan by metres.
BF16_ATOL_M, BF16_RTOL = 0.02, 0.01


def plan_once(tmp_path, checkpoint, source: str, dtype: str):
    """One run_step of an agent from ``checkpoint`` -> (its control, its planned trajectory (6, 2) m)."""
    (tmp_path / f"agent_{dtype}.yaml").write_text(f"checkpoint: {checkpoint}\ndevice: cpu\nimage_size: [96, 192]\n"
                                                  f"ego_status_source: {source}\ndtype: {dtype}\n")
    agent = VLGAAgent("localhost", 2000)
    agent.setup(str(tmp_path / f"agent_{dtype}.yaml"))
    set_route(agent, AHEAD)
    torch.manual_seed(0)  # the planner's initial noise: the same draw for both dtypes
    control = agent.run_step(_input(), 0.0)
    plan = torch.as_tensor(np.asarray(agent.planned_trajectory), dtype=torch.float32)
    agent.destroy()
    return control, plan


@pytest.mark.parametrize("source", ["sensors", "predicted"])
def test_agent_plans_with_trained_checkpoint_in_bf16_as_in_float32(tmp_path, checkpoint, source):
    control, bf16 = plan_once(tmp_path, checkpoint, source, "bfloat16")
    assert isinstance(control, VehicleControl)
    for value in (control.throttle, control.steer, control.brake):
        assert math.isfinite(value)
    assert 0.0 <= control.throttle <= 1.0 and -1.0 <= control.steer <= 1.0 and 0.0 <= control.brake <= 1.0
    _, fp32 = plan_once(tmp_path, checkpoint, source, "float32")
    assert bf16.shape == fp32.shape == (6, 2)
    bound = BF16_ATOL_M + BF16_RTOL * float(fp32.abs().max())
    assert float((bf16 - fp32).abs().max()) <= bound, (bf16, fp32)
    assert not torch.equal(bf16, fp32)  # autocast did run in bf16
