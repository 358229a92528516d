"""The FSDP2 plan on two gloo CPU processes trains, averages, checkpoints, plans and exports like one process.

Data parallelism (DDP or FSDP) minimises the mean over ranks of each rank's loss; every loss is a mean the
ranks share the normaliser of (the pointmap loss divides by the ranks' mean valid-pixel count), so that mean is
the loss of one process on the global batch, which is the reference. The flow-matching noise and times are
fixed per sample (:class:`Draws`), so a rank draws what the reference draws for the same samples. The second
half-batch has few valid LiDAR pixels: per-rank means would weight its pixels more than the reference does.
Then only the order of fp32 sums differs (the reduce-scatter adds in its own order; a matmul over 4 samples
blocks differently from one over 2), so the gradients and plans agree to fp32 tolerance, not bitwise. A
resumed sharded run repeats the uninterrupted one's sums in the same order, so that comparison is bitwise.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.distributed.checkpoint.state_dict import (get_model_state_dict, get_optimizer_state_dict,
                                                     set_model_state_dict, set_optimizer_state_dict)

# No Lightning import in this file: each spawned rank imports it, and Lightning alone takes 15 s to import.
from vlga import ema, sharded_checkpoint
from vlga.checkpoints import Checkpoint, inference_state_dict, load_weights
from vlga.data.random_batch import random_batch
from vlga.nn.flow_matching import interpolate
from vlga.policy import VLGAPolicy, load_policy_config
from vlga.sharding import shard_policy
from vlga.training.stage import Stage

pytestmark = pytest.mark.long

TINY = Path(__file__).parents[2] / "configs" / "model" / "tiny.yaml"
WORLD, HALF, SEED, MOMENTUM = 2, 2, 0, 0.3


def build() -> tuple[VLGAPolicy, Stage]:
    """The tiny joint-stage policy in the trainer's modes (frozen experts in eval mode), every expert
    checkpointing its layers as the paper-size configs do (recomputation runs inside the sharded units). In
    fp32: under bf16 autocast a matmul over 4 samples rounds differently from one over 2 (tests/training/
    test_strategy.py runs the plan with U in bfloat16 under autocast)."""
    torch.manual_seed(1)
    policy = VLGAPolicy(load_policy_config(TINY))
    for expert in policy.experts.values():
        expert.config.gradient_checkpointing = True
    stage = Stage({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["geometry.*", "action.*"])
    stage.apply(policy)
    return policy.train(), stage


def raw_batch() -> dict:
    """The global batch of WORLD * HALF samples; the last half keeps a fifth of its LiDAR pixels."""
    raw = random_batch(WORLD * HALF, (32, 64), seed=3)
    sparse = torch.rand(raw["pointmap_valid"][HALF:].shape, generator=torch.Generator().manual_seed(4)) < 0.2
    raw["pointmap_valid"][HALF:] &= sparse
    raw["pointmap"] *= raw["pointmap_valid"][..., None]
    raw["action_noise"] = torch.randn(WORLD * HALF, 6, 2, generator=torch.Generator().manual_seed(5))
    return raw


def whole(policy: VLGAPolicy) -> dict:
    return policy.processor()(raw_batch())


def halves(policy: VLGAPolicy) -> list[dict]:
    """Each rank's half of the processed global batch, as a distributed sampler splits it (split after the
    processor, which pads the prompts to the longest one in the batch it is given)."""
    batch = whole(policy)
    return [{k: v[r * HALF:(r + 1) * HALF] for k, v in batch.items()} for r in range(WORLD)]


class Draws:
    """Stands in for the planner's ``training_point``: the noise and times of sample i at step k are a function
    of (i, k) alone, so ``rows`` (a rank's samples of the global batch) draw what one process on the global
    batch draws for them."""

    def __init__(self, rows: slice = slice(None)):
        self.rows, self.step = rows, 0

    def __call__(self, actions: torch.Tensor, alpha: float, beta: float, t_min: float):
        gen = torch.Generator().manual_seed(SEED + self.step)
        noise = torch.randn(WORLD * HALF, *actions.shape[1:], generator=gen)[self.rows].to(actions)
        t = (t_min + (1 - t_min) * torch.rand(WORLD * HALF, generator=gen))[self.rows].to(actions)
        return noise, t, interpolate(actions, noise, t)


def fixed_draws(patch: pytest.MonkeyPatch, rows: slice = slice(None)) -> Draws:
    """:class:`Draws` for ``rows`` in place of the tiny policy's planner's draws (its module's import)."""
    draws = Draws(rows)
    patch.setattr(sys.modules[type(build()[0].experts["action"]).__module__], "training_point", draws)
    return draws


class Run:
    """Policy, AdamW and the EMA shadow, stepped as the trainer steps them."""

    def __init__(self, policy: VLGAPolicy, stage: Stage, draws: Draws):
        self.policy, self.stage, self.draws, self.step_count = policy, stage, draws, 0
        self.opt = torch.optim.AdamW([p for p in policy.parameters() if p.requires_grad], lr=1e-3)
        self.shadow = ema.shadow_of(policy.experts.named_parameters())

    def step(self, batch: dict) -> float:
        """The loss of ``batch``; under sharding its mean over the ranks (what the gradient is of)."""
        self.draws.step = self.step_count
        loss = self.policy(batch, self.stage.active)[0]
        loss.backward()
        self.grads = {n: ema.full(p.grad).clone() for n, p in self.policy.named_parameters() if p.requires_grad}
        self.opt.step()
        self.opt.zero_grad()
        self.step_count += 1
        ema.update(self.shadow, dict(self.policy.experts.named_parameters()), MOMENTUM)
        mean = loss.detach().clone()
        if dist.is_initialized():
            dist.all_reduce(mean)
            mean /= dist.get_world_size()
        return float(mean)

    def tensors(self) -> dict:
        """What ShardedStrategy checkpoints: this rank's shards of the weights, AdamW's state and the EMA."""
        return {"state_dict": {f"policy.{k}": v for k, v in get_model_state_dict(self.policy).items()},
                "optimizer_0": get_optimizer_state_dict(self.policy, self.opt), "vlga_ema": dict(self.shadow)}

    def checkpoint(self, path: Path) -> None:
        sharded_checkpoint.save(path, self.tensors(), {"step": self.step_count}, dist.get_rank() == 0,
                                dist.barrier, lambda meta, file: torch.save(meta, file))

    def restore(self, path: Path) -> dict:
        """Load ``path`` as ShardedStrategy does; returns what was read (this rank's shards)."""
        state = self.tensors()
        state["vlga_ema"] = {n: torch.empty_like(t) for n, t in self.shadow.items()}
        sharded_checkpoint.load_into(path, state)
        set_model_state_dict(self.policy, {k.removeprefix("policy."): v for k, v in state["state_dict"].items()})
        set_optimizer_state_dict(self.policy, self.opt, state["optimizer_0"])
        self.shadow = state["vlga_ema"]
        self.step_count = torch.load(path / sharded_checkpoint.META, weights_only=True)["step"]
        return state

    def state(self) -> dict[str, dict[str, torch.Tensor]]:
        trained = {n: ema.full(p.detach()).clone() for n, p in self.policy.named_parameters() if p.requires_grad}
        return {"trained": trained, "ema": ema.gathered(self.shadow), "grads": self.grads}


def planned(policy: VLGAPolicy, batch: dict, source: str) -> torch.Tensor:
    """(B, 6, 2) waypoints as ``VLGAModule.plan`` returns them (in eval mode, as Lightning evaluates)."""
    policy.eval()
    try:
        return policy.plan(batch, ego_status_source=source)["trajectory"]
    finally:
        policy.train()


def all_rows(t: torch.Tensor) -> torch.Tensor:
    """Every rank's rows of ``t``, in rank order (the global batch's)."""
    parts = [torch.empty_like(t) for _ in range(WORLD)]
    dist.all_gather(parts, t.contiguous())
    return torch.cat(parts)


def sharded(rank: int, out: str) -> None:
    dist.init_process_group("gloo", init_method=f"file://{out}/pg", rank=rank, world_size=WORLD)
    torch.set_num_threads(1)
    mesh = dist.device_mesh.init_device_mesh("cpu", (WORLD,))
    draws = fixed_draws(pytest.MonkeyPatch(), slice(rank * HALF, (rank + 1) * HALF))  # ends with the process
    policy, stage = build()
    batch = halves(policy)[rank]
    run = Run(shard_policy(policy, mesh), stage, draws)
    # Planning first, as `vlga test` / `vlga predict` do in a fresh process (the root unit not yet initialised).
    plans = {source: all_rows(planned(policy, batch, source)) for source in ("gt", "predicted")}
    result = {"plans": plans}
    result |= {"loss": run.step(batch), "after_1": run.state()}
    run.checkpoint(Path(out) / "last.ckpt")
    result["loss_2"], result["after_2"] = run.step(batch), run.state()
    resumed = Run(shard_policy(build()[0], mesh), stage, draws)
    read = resumed.restore(Path(out) / "last.ckpt")
    # What this rank read of the trained weights, AdamW's moments and the EMA: its own shards, not whole tensors.
    shards = [(read["state_dict"][f"policy.{n}"], p) for n, p in resumed.policy.named_parameters() if p.requires_grad]
    shards += [(read["vlga_ema"][n], p) for n, p in resumed.policy.experts.named_parameters() if p.requires_grad]
    shards += [(s["exp_avg"], resumed.policy.get_parameter(n)) for n, s in read["optimizer_0"]["state"].items()]
    result["read_rows"] = [(t.to_local().shape[0], p.shape[0]) for t, p in shards]
    result["resumed_loss_2"], result["resumed_2"] = resumed.step(batch), resumed.state()
    if rank == 0:
        torch.save(result, f"{out}/sharded.pt")
    dist.destroy_process_group()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("fsdp")
    mp.spawn(sharded, args=(str(out),), nprocs=WORLD, join=True)
    got = torch.load(out / "sharded.pt", weights_only=True)
    got["checkpoint"] = out / "last.ckpt"
    with pytest.MonkeyPatch.context() as patch:
        draws = fixed_draws(patch)
        policy, stage = build()
        ref = Run(policy, stage, draws)
        batch = whole(policy)
        plans = {source: planned(policy, batch, source) for source in ("gt", "predicted")}
        want = {"plans": plans, "loss": ref.step(batch), "after_1": ref.state()}
    return got, want


def assert_same(got: dict, want: dict, exact: bool = False) -> None:
    assert got.keys() == want.keys() and want
    for k, v in want.items():
        if exact:
            assert torch.equal(got[k], v), k
        else:
            torch.testing.assert_close(got[k], v, rtol=1e-5, atol=1e-6, msg=k)


def test_one_sharded_step_equals_one_process_on_the_global_batch(runs):
    # Gradients, not Adam's step: Adam's first step is about lr * sign(g), so a gradient that is zero up to fp32
    # noise (an attention key bias) steps by up to lr either way.
    got, want = runs
    assert got["loss"] == pytest.approx(want["loss"], rel=1e-6)
    assert_same(got["after_1"]["grads"], want["after_1"]["grads"])


def test_sharded_plans_equal_one_process_on_the_global_batch(runs):
    got, want = runs
    for source, plan in want["plans"].items():
        torch.testing.assert_close(got["plans"][source], plan, rtol=1e-5, atol=1e-5, msg=source)


def test_sharded_checkpoint_is_per_rank_files_each_rank_reads_its_shards(runs):
    got, _ = runs
    files = sorted(p.name for p in got["checkpoint"].iterdir())
    assert files == [".metadata", "__0_0.distcp", "__1_0.distcp", sharded_checkpoint.META]
    # Rank 0's reads of every trained weight, its AdamW moment and EMA: its first half of the rows (FSDP2's dim-0
    # shard), as DTensor shards; DCP reads a rank's byte ranges of the files and nothing else.
    assert got["read_rows"] and all(local == -(-full // WORLD) < full for local, full in got["read_rows"])


def test_resume_under_sharding_continues_as_the_uninterrupted_run(runs):
    got, _ = runs
    assert got["resumed_loss_2"] == got["loss_2"]
    for part in ("trained", "ema"):
        assert_same(got["resumed_2"][part], got["after_2"][part], exact=True)


def test_export_of_a_sharded_checkpoint_holds_the_runs_averaged_weights(runs):
    # What `vlga export` does with a sharded run's last.ckpt directory: one process, no process group, loads it
    # (EMA weights); the expectation is the ranks' shadows gathered whole by DTensor.full_tensor.
    got, _ = runs
    exported, _ = build()
    load_weights(exported, Checkpoint.read(got["checkpoint"]))
    policy, _ = build()
    with torch.no_grad():
        for name, p in policy.experts.named_parameters():
            if name in got["after_1"]["ema"]:
                p.copy_(got["after_1"]["ema"][name])
    want = inference_state_dict(policy)
    assert any(f"mot.experts.{n}" in want for n in got["after_1"]["ema"])  # the export holds averaged weights
    assert_same(inference_state_dict(exported), want, exact=True)
