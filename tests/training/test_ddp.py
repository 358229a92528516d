"""Two CPU processes (gloo DDP) train like one process with the same global batch."""

import subprocess
import sys

import torch

from conftest import fast
from vlga.cli import build_cli


def run(workdir, name, *extra):
    # The 8-scene set the tolerances below were measured on: over 3 AdamW steps (sign-like updates) the cosine
    # depends on which samples the 3 batches hold (0.879 for one head on the 23-scene demo set's first batches).
    cmd = [sys.executable, "-m", "vlga.cli", "fit", "--config", "configs/geometry_stage.yaml",
           *fast("--trainer.limit_train_batches", "3", "--trainer.limit_val_batches", "0"),
           "--data.synth", "{num_scenes: 8}",
           "--trainer.accelerator", "cpu", "--trainer.logger.init_args.save_dir", name, *extra]
    proc = subprocess.run(cmd, cwd=workdir, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    if "--trainer.devices" in extra:
        assert "MEMBER: 2/2" in proc.stderr + proc.stdout  # both ranks joined the gloo group
    (ckpt,) = workdir.glob(f"{name}/geometry_stage/version_0/checkpoints/last.ckpt")
    return torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]


def test_two_process_ddp_matches_single_process(workdir):
    single = run(workdir, "single", "--data.batch_size", "4")
    ddp = run(workdir, "ddp", "--data.batch_size", "2", "--trainer.devices", "2", "--trainer.strategy", "ddp")
    start = {k: v.detach() for k, v in build_cli(["--config", "configs/geometry_stage.yaml"], run=False).model.state_dict().items()}
    changed = [k for k in single if not torch.equal(single[k], start[k])]
    # Integer buffers (step counters) count the same optimizer steps in both runs.
    for k in (k for k in changed if not single[k].is_floating_point()):
        assert torch.equal(ddp[k], single[k]), f"{k}: {ddp[k]} under DDP, {single[k]} in one process"
    trained = [k for k in changed if single[k].is_floating_point()]
    assert trained, "the single-process run did not train"
    # Per-rank means of the masked pointmap loss differ slightly from one global mean; Adam then takes
    # steps of the same size in nearly the same direction, so the weights agree closely but not bitwise.
    for k in trained:
        step_single = single[k] - start[k]
        step_ddp = ddp[k] - start[k]
        cos = torch.nn.functional.cosine_similarity(step_single.flatten(), step_ddp.flatten(), dim=0)
        assert cos > 0.9, f"{k}: DDP update direction differs (cos {cos:.3f})"
        torch.testing.assert_close(step_ddp.norm(), step_single.norm(), rtol=0.2, atol=1e-6)
