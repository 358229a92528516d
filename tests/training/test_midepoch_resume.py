"""A run stopped mid-epoch — by SIGKILL after a step-level checkpoint, or by `--trainer.max_steps k` — and
continued with `--ckpt_path last` ends bitwise where an uninterrupted run ends: every tensor of the weights,
the optimizer and the EMA, the global step and the losses logged after the stop."""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from vlga.cli import main

K = 3  # the stop: 2 batches an epoch, so after epoch 1's first batch, and the continuation crosses into epoch 2
RUN = ["--config", "configs/joint_stage.yaml", "--model.init_from", "null", "--trainer.limit_train_batches", "2",
       "--trainer.limit_val_batches", "0", "--trainer.log_every_n_steps", "1",
       "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false"]


def fit(save_dir: str, *extra: str) -> None:
    assert main(["fit", *RUN, "--trainer.logger.init_args.save_dir", save_dir, *extra]) == 0


def run_state(save_dir: Path) -> dict:
    """Everything a continuation must reproduce, from the newest last.ckpt, plus the per-step losses logged."""
    ckpt = max(save_dir.glob("joint_stage/version_*/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime)
    raw = torch.load(ckpt, map_location="cpu", weights_only=True)
    losses = {}
    for metrics in save_dir.glob("joint_stage/version_*/metrics.csv"):
        for row in csv.DictReader(metrics.open()):
            if row.get("train/loss"):
                losses[int(row["step"])] = row["train/loss"]
    return {"step": raw["global_step"], "weights": raw["state_dict"], "ema": raw["vlga_ema"],
            "optimizer": raw["optimizer_states"], "schedulers": raw["lr_schedulers"], "losses": losses}


def assert_identical(a, b, where: str = "") -> None:
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_identical(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_identical(x, y, f"{where}[{i}]")
    else:
        assert a == b, where


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The uninterrupted run of 2K steps."""
    work = tmp_path_factory.mktemp("straight")
    shutil.copytree(Path(__file__).parents[2] / "configs", work / "configs")
    cwd = os.getcwd()
    os.chdir(work)
    try:
        fit("runs", "--trainer.max_steps", str(2 * K))
    finally:
        os.chdir(cwd)
    state = run_state(work / "runs")
    assert state["step"] == 2 * K and sorted(state["losses"]) == list(range(2 * K))
    return state


def test_max_steps_then_continue_equals_straight(straight, workdir):
    fit("split", "--trainer.max_steps", str(K))
    first = run_state(workdir / "split")
    assert first["step"] == K
    fit("split", "--trainer.max_steps", str(2 * K), "--ckpt_path", "last")
    resumed = run_state(workdir / "split")
    assert resumed["step"] == 2 * K  # today's bug: the continuation trained no step
    assert any(not torch.equal(first["weights"][k], straight["weights"][k]) for k in first["weights"])
    assert_identical(resumed, straight)


def test_sigkill_after_a_step_checkpoint_then_resume_equals_straight(straight, workdir):
    marker = workdir / "paused"
    pause = json.dumps([{"class_path": "pause.PauseBeforeStep", "init_args": {"at": K, "marker": str(marker)}}])
    # The child computes with as many threads as this process, or float reductions need not agree bitwise.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
           "OMP_NUM_THREADS": str(torch.get_num_threads())}
    proc = subprocess.Popen([sys.executable, "-m", "vlga.cli", "fit", *RUN, "--trainer.max_steps", str(2 * K),
                             "--trainer.logger.init_args.save_dir", "killed", "--checkpoint.every_n_train_steps",
                             "1", "--trainer.callbacks", pause], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 240
        while not marker.exists():
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the run never reached the pause"
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert run_state(workdir / "killed")["step"] == K
    fit("killed", "--trainer.max_steps", str(2 * K), "--ckpt_path", "last")
    # The losses: steps < K as the killed run logged them (flushed with its checkpoints), the rest resumed.
    assert_identical(run_state(workdir / "killed"), straight)
