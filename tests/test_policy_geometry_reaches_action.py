"""G reaches A through the MoT mask in a trained tiny policy; no_geometry leaves it no path (issue #14).

Only G's input moves: the batch's images become the other sample's (the demo train batch's two samples come
from two scenes) while U's embed is pinned to the original images. P reads only the images' shape and A
none, so U's and P's outputs must stay bit-identical, and whatever moves the plan came through G's tokens.

"Trained": each row takes STEPS AdamW steps on its own YAML's losses (configs/ablation/*.yaml: full_vlga
trains G and A on flow + 0.1 pointmap; no_geometry drops G and trains A on flow). Adam moves a coordinate by
up to about lr per step whatever its gradient's scale, so 4 steps at 1e-3 move each trained weight by up to
~4e-3: every one changes, G's and A's weight norms move by over 1 % (asserted; 3.7 % and 1.7 % measured)
and the pointmap loss falls, so the plans come from weights the joint losses wrote, not from the init. The
joint stage's 20 warm-up steps would keep 4 steps near zero lr: the init in all but name. Whether a
converged A *uses* G is `vlga ablate`'s question, not a unit test's.
"""

from pathlib import Path

import pytest
import torch

from vlga.config import read_yaml
from vlga.data.datamodule import NuScenesDataModule
from vlga.policy import VLGAPolicy, load_policy_config
from vlga.training.module import VLGAModule
from vlga.training.optim import OptimizerConfig

CONFIGS = Path(__file__).parents[1] / "configs"
TINY = load_policy_config(CONFIGS / "model/tiny.yaml")
STEPS, LR = 4, 1e-3
# Re-planning the same input is bit-identical (asserted), and a G that A could not see would leave the plan
# bit-identical too (the no_geometry row). 1 cm is the resolution of the paper's L2 tables and over 10^3 times
# fp32's rounding of a ~24 m plan (~2e-6 m); the trained policy's plan moves by ~20 cm (~50 cm at init).
MIN_SHIFT_M = 0.01


@pytest.fixture(scope="module")
def data():
    dm = NuScenesDataModule(batch_size=2)
    dm.processor = VLGAPolicy(TINY).processor()
    dm.prepare_data()
    dm.setup("fit")
    batch = dm.on_after_batch_transfer(next(iter(dm.train_dataloader())), 0)
    assert batch["scene_token"][0] != batch["scene_token"][1]  # the swapped images show another scene
    return dm, batch


def train(row: str, data) -> tuple[VLGAPolicy, dict]:
    """The row's policy after STEPS AdamW steps on its losses; how far G and A moved and the losses seen."""
    dm, batch = data
    model = read_yaml(CONFIGS / "ablation" / f"{row}.yaml")["model"]
    joint = read_yaml(CONFIGS / "joint_stage.yaml")["model"]
    torch.manual_seed(0)
    optimizer = OptimizerConfig(**{**joint["optimizer"], "lr": LR, "warmup_steps": 0})
    module = VLGAModule(TINY, model["stage"], optimizer, drop_experts=model.get("drop_experts"))
    module.prepare(dm, load_init=False)  # as a fit starts
    policy = module.policy
    trained = {n: p for n, p in policy.experts.named_parameters() if p.requires_grad}
    init = {n: p.detach().clone() for n, p in trained.items()}
    adamw = module.configure_optimizers()["optimizer"]  # its schedule is never stepped: lr stays LR
    losses = []
    policy.train()
    for step in range(STEPS):
        torch.manual_seed(step)  # the flow-matching noise and times, as training_step draws them
        total, parts = policy(batch, module.stage.active)
        adamw.zero_grad()
        total.backward()
        adamw.step()
        losses.append({k: v.item() for k, v in parts.items()})
    moved = {}
    for expert in {n.partition(".")[0] for n in trained}:
        names = [n for n in trained if n.startswith(f"{expert}.")]
        delta = torch.stack([(trained[n].detach() - init[n]).square().sum() for n in names]).sum().sqrt()
        moved[expert] = (delta / torch.stack([init[n].square().sum() for n in names]).sum().sqrt()).item()
    unmoved = [n for n in trained if torch.equal(trained[n].detach(), init[n])]
    return policy.eval(), {"moved": moved, "unmoved": unmoved, "losses": losses}


@pytest.fixture(scope="module")
def full_vlga(data):
    return train("full_vlga", data)


@pytest.fixture(scope="module")
def no_geometry(data):
    return train("no_geometry", data)


def plan(policy: VLGAPolicy, batch: dict, source: str, geometry_images: torch.Tensor | None = None) -> dict:
    """policy.plan from fixed noise; with ``geometry_images`` the batch carries them and U still sees the
    batch's own images (P reads only their shape), so only G's input differs."""
    noise = torch.randn(2, 6, 2, generator=torch.Generator().manual_seed(3))
    if geometry_images is None:
        return policy.plan({**batch, "action_noise": noise}, ego_status_source=source)
    understanding = policy.experts["understanding"]
    embed = understanding.embed
    understanding.embed = lambda b, upstream: embed({**b, "images": batch["images"]}, upstream)
    try:
        return policy.plan({**batch, "images": geometry_images, "action_noise": noise},
                           ego_status_source=source)
    finally:
        del understanding.embed


def upstream_of_geometry(out: dict) -> dict:
    return {k: v for k, v in out.items() if k.startswith(("understanding.", "perception."))}


def test_both_rows_trained_on_their_losses(full_vlga, no_geometry):
    for (_, record), experts in ((full_vlga, {"geometry", "action"}), (no_geometry, {"action"})):
        assert set(record["moved"]) == experts and not record["unmoved"]
        assert min(record["moved"].values()) > 0.01, record["moved"]
        assert all(torch.isfinite(torch.tensor(list(step.values()))).all() for step in record["losses"])
    pointmap = [step["geometry.pointmap"] for step in full_vlga[1]["losses"]]
    assert pointmap[-1] < pointmap[0], pointmap


def test_geometry_input_moves_the_plan_and_nothing_before_geometry(full_vlga, data):
    policy, batch = full_vlga[0], data[1]
    for source in ("gt", "predicted"):  # A's ego-status token from the batch / from P's read-out
        base = plan(policy, batch, source)
        moved = plan(policy, batch, source, geometry_images=batch["images"].flip(0))
        assert "geometry.hidden" in base, "the plan did not run G"
        upstream = upstream_of_geometry(base)
        assert {k.partition(".")[0] for k in upstream} == {"understanding", "perception"}
        for key, value in upstream.items():  # the mask: G's new tokens reach neither U nor P
            assert torch.equal(moved[key], value), (source, key)
        assert not torch.equal(moved["geometry.hidden"], base["geometry.hidden"])
        shift_m = (moved["trajectory"] - base["trajectory"]).norm(dim=-1).amax(dim=1)  # (B,) worst waypoint
        assert (shift_m > MIN_SHIFT_M).all(), (source, shift_m)
    # the float-noise floor: re-planning the same input gives the same bits
    assert torch.equal(plan(policy, batch, source)["trajectory"], base["trajectory"])


def test_no_geometry_row_has_no_geometry_stream(no_geometry, data):
    policy, batch = no_geometry[0], data[1]
    assert "geometry" not in policy.experts and "geometry" not in policy.experts["action"].sees
    assert not any(n.startswith("geometry.") for n, _ in policy.experts.named_parameters())
    base = plan(policy, batch, "predicted")  # Tab. 5's setting; which source A reads does not bear on G
    moved = plan(policy, batch, "predicted", geometry_images=batch["images"].flip(0))
    assert not any(k.startswith("geometry.") for k in base) and base.keys() == moved.keys()
    for key, value in base.items():
        assert torch.equal(moved[key], value), key
