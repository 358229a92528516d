"""The FSDP2 plan on two gloo CPU processes trains, averages, checkpoints and exports like one process.

Data parallelism (DDP or FSDP) minimises the mean over ranks of each rank's loss, and each rank draws its
step's noise from the same seed. The reference is therefore one process that runs the same two half-batches
with the same seeds and averages their gradients. Then only the order of one fp32 sum differs (the
reduce-scatter adds in its own order), so after one step the weights agree to fp32 tolerance, not bitwise.
A resumed sharded run repeats the uninterrupted one's sums in the same order, so that comparison is bitwise.
(Later steps are not compared with the reference: bf16 autocast rounds the fp32-close weights, and one
flipped rounding moves a gradient by bf16's 1e-3, which Adam turns into a visible step.)
"""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.distributed.checkpoint.state_dict import (StateDictOptions, get_model_state_dict,
                                                     get_optimizer_state_dict, set_model_state_dict,
                                                     set_optimizer_state_dict)

# No Lightning import in this file: each spawned rank imports it, and Lightning alone takes 15 s to import.
from vlga import ema
from vlga.checkpoints import Checkpoint, inference_state_dict, load_weights
from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy, load_policy_config
from vlga.sharding import shard_policy
from vlga.training.stage import Stage

TINY = Path(__file__).parents[2] / "configs" / "model" / "tiny.yaml"
WORLD, HALF, SEED, MOMENTUM = 2, 2, 0, 0.3
FULL = StateDictOptions(full_state_dict=True, cpu_offload=True)


def build() -> tuple[VLGAPolicy, Stage]:
    """The tiny joint-stage policy, U in bfloat16 as its published-weights loader leaves it, every expert
    checkpointing its layers as the paper-size configs do (recomputation runs inside the sharded units)."""
    torch.manual_seed(1)
    policy = VLGAPolicy(load_policy_config(TINY))
    for expert in policy.experts.values():
        expert.config.gradient_checkpointing = True
    stage = Stage({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["geometry.*", "action.*"])
    stage.apply(policy)
    policy.experts["understanding"].to(torch.bfloat16)
    return policy, stage


def halves(policy: VLGAPolicy) -> list[dict]:
    raw = random_batch(WORLD * HALF, (32, 64), seed=3)
    return [policy.processor()({k: v[r * HALF:(r + 1) * HALF] for k, v in raw.items()}) for r in range(WORLD)]


class Run:
    """Policy, AdamW and the EMA shadow, stepped as the trainer steps them."""

    def __init__(self, policy: VLGAPolicy, stage: Stage):
        self.policy, self.stage, self.step_count = policy, stage, 0
        self.opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
        self.shadow = ema.shadow_of(policy.experts.named_parameters())

    def step(self, batches: list[dict]) -> float:
        """The mean loss over ``batches`` and, under sharding, over the ranks (what the gradient is of)."""
        losses = []
        for batch in batches:
            torch.manual_seed(SEED + self.step_count)  # as VLGAModule.training_step
            with torch.autocast("cpu", dtype=torch.bfloat16):  # precision bf16-mixed
                losses.append(self.policy(batch, self.stage.active)[0])
        (sum(losses) / len(losses)).backward()
        self.opt.step()
        self.opt.zero_grad()
        self.step_count += 1
        ema.update(self.shadow, dict(self.policy.experts.named_parameters()), MOMENTUM)
        mean = torch.stack(losses).detach().mean()
        if dist.is_initialized():
            dist.all_reduce(mean)
            mean /= dist.get_world_size()
        return float(mean)

    def checkpoint(self) -> dict:
        """What the strategy writes (whole tensors), read back as from disk: nothing aliases the live state."""
        ckpt = {"state_dict": get_model_state_dict(self.policy, options=FULL),
                "optimizer": get_optimizer_state_dict(self.policy, self.opt, options=FULL),
                "step": self.step_count, "vlga_ema": ema.gathered(self.shadow)}
        return from_disk(ckpt)

    def restore(self, ckpt: dict) -> None:
        ckpt = from_disk(ckpt)  # loading distributes the dict's tensors in place
        load = StateDictOptions(full_state_dict=True, broadcast_from_rank0=True)
        set_model_state_dict(self.policy, ckpt["state_dict"], options=load)
        set_optimizer_state_dict(self.policy, self.opt, ckpt["optimizer"], options=load)
        self.step_count = ckpt["step"]
        self.shadow = ema.placed(ckpt["vlga_ema"], dict(self.policy.experts.named_parameters()))

    def state(self) -> dict[str, dict[str, torch.Tensor]]:
        trained = {n: ema.full(p.detach()).clone() for n, p in self.policy.named_parameters() if p.requires_grad}
        return {"trained": trained, "ema": ema.gathered(self.shadow)}


def from_disk(obj):
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def sharded(rank: int, out: str) -> None:
    dist.init_process_group("gloo", init_method=f"file://{out}/pg", rank=rank, world_size=WORLD)
    torch.set_num_threads(1)
    mesh = dist.device_mesh.init_device_mesh("cpu", (WORLD,))
    policy, stage = build()
    batch = halves(policy)[rank]
    run = Run(shard_policy(policy, mesh), stage)
    result = {"loss": run.step([batch]), "after_1": run.state(), "checkpoint": run.checkpoint()}
    result["loss_2"], result["after_2"] = run.step([batch]), run.state()
    resumed = Run(shard_policy(build()[0], mesh), stage)
    resumed.restore(result["checkpoint"])
    result["resumed_loss_2"], result["resumed_2"] = resumed.step([batch]), resumed.state()
    if rank == 0:
        torch.save(result, f"{out}/sharded.pt")
    dist.destroy_process_group()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("fsdp")
    mp.spawn(sharded, args=(str(out),), nprocs=WORLD, join=True)
    got = torch.load(out / "sharded.pt", weights_only=True)
    policy, stage = build()
    ref = Run(policy, stage)
    want = {"loss": ref.step(halves(policy)), "after_1": ref.state(), "checkpoint": ref.checkpoint()}
    return got, want


def assert_same(got: dict, want: dict, exact: bool = False) -> None:
    assert got.keys() == want.keys() and want
    for k, v in want.items():
        if exact:
            assert torch.equal(got[k], v), k
        else:
            torch.testing.assert_close(got[k], v, rtol=1e-5, atol=1e-6, msg=k)


def test_one_sharded_step_equals_one_process_on_the_global_batch(runs):
    got, want = runs
    assert got["loss"] == pytest.approx(want["loss"], rel=1e-6)
    assert_same(got["after_1"]["trained"], want["after_1"]["trained"])
    assert_same(got["after_1"]["ema"], want["after_1"]["ema"])


def test_resume_under_sharding_continues_as_the_uninterrupted_run(runs):
    got, _ = runs
    assert got["resumed_loss_2"] == got["loss_2"]
    for part in ("trained", "ema"):
        assert_same(got["resumed_2"][part], got["after_2"][part], exact=True)


def test_export_of_a_sharded_checkpoint_matches_the_unsharded_one(runs, tmp_path):
    # What `vlga export` does with a run's last.ckpt: a fresh single-process policy loads it (EMA weights).
    exports = [export_of(run["checkpoint"], tmp_path / f"{i}.ckpt") for i, run in enumerate(runs)]
    # The frozen perception front end's BatchNorms run in training mode, so their running statistics follow
    # each rank's own half-batch (one process: both halves in turn); they are no weights of this plan's.
    exports = [{k: v for k, v in e.items() if ".running_" not in k and "num_batches_tracked" not in k}
               for e in exports]
    assert_same(exports[0], exports[1])


def export_of(ckpt: dict, path: Path) -> dict[str, torch.Tensor]:
    torch.save({"state_dict": {f"policy.{k}": v for k, v in ckpt["state_dict"].items()},
                "vlga_ema": ckpt["vlga_ema"]}, path)
    policy, _ = build()
    load_weights(policy, Checkpoint.read(path))
    return inference_state_dict(policy)
