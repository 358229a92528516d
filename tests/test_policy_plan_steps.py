"""The split sampling step: the planner's conditioning and the MoT's mask / positions are built once per plan,
each step embeds only the actions; plans equal today's per-step re-embed (compiled: tests/training/test_compile.py)."""

from pathlib import Path

import pytest
import torch

import vlga.heads.unidrivevla_conditioning as conditioning_module
import vlga.mot.attention as attention_module
from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy, load_policy_config

TINY = Path(__file__).parents[1] / "configs/model/tiny.yaml"


def tiny() -> VLGAPolicy:
    torch.manual_seed(0)
    return VLGAPolicy(load_policy_config(TINY)).eval()


def demo(policy: VLGAPolicy, seed: int = 0) -> dict:
    batch = policy.processor()(random_batch(1, (64, 96), seed=seed))
    batch["action_noise"] = torch.randn(1, 6, 2, generator=torch.Generator().manual_seed(seed + 1))
    return batch


def todays_step(policy: VLGAPolicy, batch: dict, **kwargs) -> torch.Tensor:
    """The plan with the planner's split hidden: every step re-embeds and rebuilds the mask (the fallback)."""
    planner = policy.experts[policy.config.planner]
    planner.condition = lambda *_: None
    try:
        return policy.plan(batch, **kwargs)["trajectory"]
    finally:
        del planner.condition


@pytest.fixture(scope="module")
def policy():
    return tiny()


@pytest.mark.parametrize("source", ["gt", "predicted"])
def test_split_plan_equals_todays_step(policy, source):
    batch = demo(policy)
    split = policy.plan(batch, ego_status_source=source)["trajectory"]
    # today's step: tests/test_policy.py compares it with the full recompute
    torch.testing.assert_close(split, todays_step(policy, batch, ego_status_source=source), atol=1e-5, rtol=0)


class Counts:
    """Calls of the per-plan parts: the dense mask, the RoPE tables, the status / history tokens and the time
    embedding's frequencies."""

    def __init__(self, policy: VLGAPolicy, monkeypatch):
        self.n = {"mask": 0, "rope": 0, "status": 0, "history": 0, "frequencies": 0}
        tokens = policy.experts["action"].tokens
        for key, module in (("rope", policy.mot.rope), ("status", tokens.status_mlp),
                            ("history", tokens.hist_traj_encoder)):
            module.register_forward_hook(lambda *_, key=key: self.bump(key))
        for key, where, name in (("mask", attention_module, "dense_mask"),
                                 ("frequencies", conditioning_module, "time_frequencies")):
            original = getattr(where, name)
            monkeypatch.setattr(where, name, lambda *a, key=key, original=original, **k: self.bump(key) or
                                original(*a, **k))

    def bump(self, key: str) -> None:
        self.n[key] += 1

    def take(self) -> dict[str, int]:
        out, self.n = self.n, dict.fromkeys(self.n, 0)
        return out


def test_mask_positions_and_conditioning_are_built_once_per_plan(monkeypatch):
    policy = tiny()  # hooks stay on this policy only
    steps = policy.experts["action"].config.num_sample_steps
    assert steps == 10
    counts = Counts(policy, monkeypatch)
    batch = demo(policy)
    times: dict[str, float] = {}
    policy.plan(batch, times=times)
    # once for the U/P/G prefix, once for all sampling steps together
    assert counts.take() == {"mask": 2, "rope": 2, "status": 1, "history": 1, "frequencies": 1}
    assert set(times) == {"encode", "mask", "steps"} and all(v > 0 for v in times.values())
    todays_step(policy, batch)
    assert counts.take() == {"mask": 1 + steps, "rope": 1 + steps, "status": steps, "history": steps,
                             "frequencies": steps}


def test_a_planner_without_the_split_plans_as_before():
    policy = tiny()
    policy.experts["action"].condition = lambda *_: None  # what Expert.condition gives a plug-in planner
    batch = demo(policy)
    cached = policy.plan(batch)["trajectory"]
    torch.testing.assert_close(cached, policy.plan(batch, cached=False)["trajectory"], atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="needs cached=True and a planner that splits its embed"):
        policy.plan(batch, compile=True)


@pytest.mark.parametrize("source, decoded", [("gt", False), ("predicted", True)])
def test_the_agents_lean_plan_decodes_p_only_for_the_predicted_status(policy, monkeypatch, source, decoded):
    """The agent's plan: ``prefix_outputs=False`` skips the read-outs the planner does not read (P's stage-2
    decoder runs only where the status token takes P's predicted ego status), ``split_attention`` runs the
    prefix's attention per expert; the trajectory is unchanged."""
    batch = demo(policy)
    full = policy.plan(batch, ego_status_source=source)
    assert "perception.ego_status" in full
    front_end = policy.experts["perception"].front_end
    calls = []
    monkeypatch.setattr(front_end, "decode", lambda *a: calls.append(1) or type(front_end).decode(front_end, *a))
    lean = policy.plan(batch, ego_status_source=source, prefix_outputs=False, split_attention=True)
    assert set(lean) == {"trajectory"}
    assert len(calls) == decoded
    torch.testing.assert_close(lean["trajectory"], full["trajectory"], atol=1e-5, rtol=0)
