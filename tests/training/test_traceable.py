"""The whole training step and plan() trace without a data-dependent op: under FakeTensorMode (tiny and the
published VLGA-Base architecture, shape only) and on the meta device."""

import dataclasses
from pathlib import Path

import pytest
import torch
from torch._subclasses.fake_tensor import FakeTensorMode

from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy, load_policy_config, without_weights
from vlga.training.stage import Stage

pytestmark = pytest.mark.long

MODELS = Path(__file__).parents[2] / "configs/model"
JOINT = Stage({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["geometry.*", "action.*"])


def shape_only_config(name: str):
    """``name`` without its weight files, on SDPA, and plan() sampling in two Euler steps: each step runs the
    same code on the prefix's cache, so two show the carry from one step to the next (the configs take 10)."""
    config = without_weights(load_policy_config(MODELS / name))
    config.experts[config.planner].config["num_sample_steps"] = 2
    return dataclasses.replace(config, mot=dataclasses.replace(config.mot, attention_backend="sdpa"))


def joint_step_and_plan(policy: VLGAPolicy, batch: dict) -> torch.Tensor:
    loss, parts = policy.losses(batch, JOINT.active)
    assert set(parts) == set(JOINT.active) and loss.shape == ()
    loss.backward()
    for name, p in policy.named_parameters():
        assert (p.grad is not None) == p.requires_grad, name
    return policy.plan(batch)["trajectory"]


@pytest.mark.parametrize("model", ["tiny.yaml", "vlga_base.yaml"])
def test_joint_step_and_plan_under_fake_tensors(model):
    # Any .item() / .tolist() / bool(tensor) raises DataDependentOutputException.
    mode = FakeTensorMode()
    with mode:
        policy = VLGAPolicy(shape_only_config(model))
        JOINT.apply(policy)
    batch = policy.processor()(random_batch(1, (64, 96)))
    fake = {k: mode.from_tensor(v) if torch.is_tensor(v) else v for k, v in batch.items()}
    with mode:
        trajectory = joint_step_and_plan(policy, fake)
    assert trajectory.shape == (1, 6, 2)


def test_joint_step_and_plan_on_the_meta_device():
    with torch.device("meta"):
        policy = VLGAPolicy(shape_only_config("tiny.yaml"))
    JOINT.apply(policy)
    batch = policy.processor()(random_batch(2, (64, 96)))
    batch = {k: v.to("meta") if torch.is_tensor(v) else v for k, v in batch.items()}
    trajectory = joint_step_and_plan(policy, batch)
    assert trajectory.shape == (2, 6, 2) and trajectory.is_meta
