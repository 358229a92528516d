"""VLGAPolicy with the real built-in experts (tiny config) on a demo batch."""

from pathlib import Path

import pytest
import torch

from vlga.data.datamodule import NuScenesDataModule
from vlga.policy import VLGAPolicy, load_policy_config

TINY = str(Path(__file__).parents[1] / "configs/model/tiny.yaml")


@pytest.fixture(scope="module")
def demo_batch():
    dm = NuScenesDataModule(batch_size=2)
    dm.processor = VLGAPolicy(load_policy_config(TINY)).processor()
    dm.prepare_data()
    dm.setup("fit")
    return dm.on_after_batch_transfer(next(iter(dm.val_dataloader())), 0)


@pytest.fixture
def policy():
    torch.manual_seed(0)
    p = VLGAPolicy(load_policy_config(TINY)).eval()
    for name in ("understanding", "perception"):
        p.experts[name].requires_grad_(False)
    return p


def test_frozen_prefix_phase_equals_one_joint_call(policy, demo_batch):
    torch.manual_seed(5)  # A draws its flow-matching noise and time in embed
    split = policy.run(demo_batch, {"geometry", "action"}, split_frozen=True)
    torch.manual_seed(5)
    joint = policy.run(demo_batch, {"geometry", "action"}, split_frozen=False)
    for name, key in (("geometry", "hidden"), ("action", "velocity")):
        torch.testing.assert_close(split.outputs[name][key], joint.outputs[name][key], atol=1e-5, rtol=1e-4)
    # frozen U/P ran without autograd; G (trainable) kept its graph
    assert not split.outputs["perception"]["hidden"].requires_grad
    assert split.outputs["geometry"]["hidden"].requires_grad


def test_geometry_stage_runs_no_action_expert(policy, demo_batch):
    calls = []
    original = policy.experts["action"].embed
    policy.experts["action"].embed = lambda *a, **k: calls.append("embed") or original(*a, **k)
    loss, parts = policy.losses(demo_batch, {"geometry.pointmap": 1.0, "action.flow": 0.0})
    assert set(parts) == {"geometry.pointmap"} and torch.isfinite(loss) and not calls


def test_cached_plan_equals_full_recompute(policy, demo_batch):
    noise = torch.randn(2, 6, 2, generator=torch.Generator().manual_seed(3))
    for source in ("gt", "predicted"):
        policy.experts["action"].ego_status_source = source
        cached = policy.plan({**demo_batch, "action_noise": noise}, cached=True)["trajectory"]
        full = policy.plan({**demo_batch, "action_noise": noise}, cached=False)["trajectory"]
        torch.testing.assert_close(cached, full, atol=1e-5, rtol=1e-4)


def test_bf16_autocast_runs_the_whole_policy(policy, demo_batch):
    # frozen U and P stored in bf16, as their published weights load, next to fp32 G and A, training
    for name in ("understanding", "perception"):
        policy.experts[name].to(torch.bfloat16)
    policy.train()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss, _ = policy.losses(demo_batch, {"geometry.pointmap": 1.0, "action.flow": 1.0})
        traj = policy.eval().plan(demo_batch)["trajectory"]
    assert torch.isfinite(loss) and torch.isfinite(traj).all() and traj.shape == (2, 6, 2)


def test_unknown_loss_key_is_named(policy, demo_batch):
    with pytest.raises(KeyError, match="unknown loss 'geometry.pointmp'"):
        policy.losses(demo_batch, {"geometry.pointmp": 1.0})


def test_an_active_loss_without_its_labels_is_named(policy, demo_batch):
    # The demo set carries no map polylines: an active map loss is not produced, and is not left out silently.
    assert "gt_map_pts" not in demo_batch
    with pytest.raises(ValueError, match=r"active loss 'perception.map' \(weight 1\) was not produced") as err:
        policy.losses(demo_batch, {"perception.map": 1.0, "action.flow": 1.0})
    assert "\n" not in str(err.value)
    _, parts = policy.losses(demo_batch, {"perception.map": 0.0, "action.flow": 1.0})  # off: not needed
    assert set(parts) == {"action.flow"}


def test_an_active_loss_of_a_head_the_config_leaves_out_is_named(demo_batch):
    cfg = load_policy_config(TINY)
    cfg.experts["perception"].config["occupancy_head"] = False
    policy = VLGAPolicy(cfg)
    with pytest.raises(ValueError, match="active loss 'perception.occupancy' .*expert 'perception' gave: "
                                         "detection, ego_status"):
        policy.losses(demo_batch, {"perception.occupancy": 1.0, "perception.detection": 1.0})


def test_drop_experts_removes_the_stream_everywhere():
    cfg = load_policy_config(TINY)
    p = VLGAPolicy(cfg, drop=["geometry"])
    assert "geometry" not in p.experts and p.experts["action"].sees == ("understanding", "perception")
    with pytest.raises(ValueError, match="planner cannot be dropped"):
        VLGAPolicy(cfg, drop=["action"])
