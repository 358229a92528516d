"""Two CPU processes (gloo DDP) compute the gradients of one process on the same global batch.

The ranks run :class:`torch.nn.parallel.DistributedDataParallel` over the tiny joint-stage policy, each on its
half of the global batch, with the same per-sample flow-matching draws as the one process (the helpers of
test_sharding.py: fp32, a half-batch with few valid LiDAR pixels). After one backward every rank holds the
all-reduced mean gradient, which must equal the single process's to fp32 tolerance: ranks that stepped alone
(no all-reduce) would hold their own half's gradients, and per-rank loss means would weight the sparse half's
pixels more. One short Lightning run checks that `vlga fit --trainer.strategy ddp` trains on two ranks.
"""

import subprocess
import sys

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from torch.nn.parallel import DistributedDataParallel

# No conftest import: a spawned rank imports this file, and there `conftest` may name tests/conftest.py.
from test_sharding import HALF, WORLD, assert_same, build, fixed_draws, halves, whole

pytestmark = pytest.mark.long


def gradients(policy) -> dict[str, torch.Tensor]:
    return {n: p.grad.clone() for n, p in policy.named_parameters() if p.requires_grad}


def ddp_rank(rank: int, out: str) -> None:
    dist.init_process_group("gloo", init_method=f"file://{out}/pg", rank=rank, world_size=WORLD)
    torch.set_num_threads(1)
    fixed_draws(pytest.MonkeyPatch(), slice(rank * HALF, (rank + 1) * HALF))  # ends with the process
    policy, stage = build()
    batch = halves(policy)[rank]
    ddp = DistributedDataParallel(policy)  # held: its reducer all-reduces in backward
    loss = ddp(batch, stage.active)[0]
    loss.backward()
    grads = gradients(policy)
    mean = loss.detach().clone()
    dist.all_reduce(mean)
    other = [None] * WORLD
    dist.all_gather_object(other, grads)
    if rank == 0:
        torch.save({"loss": float(mean) / WORLD, "grads": other}, f"{out}/ddp.pt")
    dist.destroy_process_group()


def test_two_rank_ddp_gradients_equal_one_process_on_the_global_batch(tmp_path, monkeypatch):
    mp.spawn(ddp_rank, args=(str(tmp_path),), nprocs=WORLD, join=True)
    got = torch.load(tmp_path / "ddp.pt", weights_only=True)
    fixed_draws(monkeypatch)
    policy, stage = build()
    loss = policy(whole(policy), stage.active)[0]
    loss.backward()
    want = gradients(policy)
    assert got["loss"] == pytest.approx(float(loss), rel=1e-6)
    assert_same(got["grads"][1], got["grads"][0], exact=True)  # DDP leaves every rank the same gradient
    assert_same(got["grads"][0], want)


def test_lightning_ddp_fit_on_two_ranks(workdir):
    cmd = [sys.executable, "-m", "vlga.cli", "fit", "--config", "configs/geometry_stage.yaml",
           "--trainer.max_epochs", "1", "--trainer.limit_train_batches", "2", "--trainer.limit_val_batches", "0",
           "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false",
           "--data.batch_size", "2", "--trainer.devices", "2", "--trainer.strategy", "ddp",
           "--trainer.accelerator", "cpu", "--trainer.logger.init_args.save_dir", "ddp"]
    proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "MEMBER: 2/2" in proc.stderr + proc.stdout  # both ranks joined the gloo group
    (ckpt,) = workdir.glob("ddp/geometry_stage/version_0/checkpoints/last.ckpt")
    state = torch.load(ckpt, map_location="cpu", weights_only=True)
    assert state["global_step"] == 2
