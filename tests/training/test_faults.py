"""Faults in a training run: a NaN loss stops it in one line and keeps the last good checkpoint; a checkpoint
write that fails midway leaves the previous last.ckpt intact; SIGTERM saves a checkpoint, then exits."""

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from vlga.cli import main
from vlga.policy import VLGAPolicy
from vlga.training import checkpointing

pytestmark = pytest.mark.long

RUN = ["fit", "--config", "configs/geometry_stage.yaml", "--trainer.limit_train_batches", "3",
       "--trainer.limit_val_batches", "0", "--trainer.enable_progress_bar", "false",
       "--trainer.enable_model_summary", "false", "--checkpoint.every_n_train_steps", "1"]


def last_ckpt(workdir: Path) -> Path:
    return next(workdir.glob("runs/geometry_stage/version_0/checkpoints/last.ckpt"))


def test_nan_loss_stops_in_one_line_and_keeps_the_last_good_checkpoint(workdir, capsys, monkeypatch):
    losses = VLGAPolicy.losses
    calls = []

    def poisoned(self, batch, weights):
        total, parts = losses(self, batch, weights)
        calls.append(1)
        if len(calls) == 3:  # the third step: global step 2
            parts = {**parts, "geometry.pointmap": parts["geometry.pointmap"] * float("nan")}
            total = total * float("nan")
        return total, parts

    monkeypatch.setattr(VLGAPolicy, "losses", poisoned)
    assert main([*RUN, "--trainer.max_steps", "5"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "step 2" in errors[0] and "'geometry.pointmap'" in errors[0], errors
    raw = torch.load(last_ckpt(workdir), map_location="cpu", weights_only=True)
    assert raw["global_step"] == 2  # the update the NaN would have made never happened
    tensors = [*raw["state_dict"].values(), *raw["vlga_ema"].values()]
    assert all(torch.isfinite(t).all() for t in tensors if t.is_floating_point())


def test_failed_checkpoint_write_leaves_the_previous_last_ckpt(workdir, capsys, monkeypatch):
    save = torch.save
    seen = {}

    def disk_fills(obj, f):
        if obj["global_step"] == 3:
            seen["before"] = last_ckpt(workdir).read_bytes()
            f.write(b"\0" * 4096)  # part of the file reaches the disk, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(last_ckpt(workdir)))
        save(obj, f)

    monkeypatch.setattr(checkpointing.torch, "save", disk_fills)
    assert main([*RUN, "--trainer.max_steps", "5"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "No space left on device" in errors[0] and "last.ckpt" in errors[0], errors
    assert last_ckpt(workdir).read_bytes() == seen["before"]
    assert torch.load(last_ckpt(workdir), map_location="cpu", weights_only=True)["global_step"] == 2
    assert not list(last_ckpt(workdir).parent.glob(".*.tmp"))


def test_sigterm_saves_a_checkpoint_then_exits(workdir):
    marker = workdir / "paused"
    pause = json.dumps([{"class_path": "pause.PauseBeforeStep", "init_args": {"at": 2, "marker": str(marker)}}])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "vlga.cli", *RUN, "--trainer.max_steps", "6",
                             "--checkpoint.every_n_train_steps", "100", "--trainer.callbacks", pause],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while not marker.exists():
            assert proc.poll() is None, proc.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "the run never reached the pause"
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == checkpointing.SIGTERM_EXIT, err[-2000:]
    assert "Traceback" not in err and "stopped by SIGTERM at step 3" in err
    # Not a step-interval save (every 100): the one SIGTERM made, after the step under way finished.
    assert torch.load(last_ckpt(workdir), map_location="cpu", weights_only=True)["global_step"] == 3
