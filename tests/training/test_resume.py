"""A run interrupted at an epoch boundary and resumed from its last.ckpt ends where an uninterrupted one does."""

from pathlib import Path

import torch

from conftest import fast
from vlga.cli import main


def final_weights(run: Path) -> dict:
    (ckpt,) = sorted(run.glob("version_*/checkpoints/last.ckpt"))[-1:]
    raw = torch.load(ckpt, map_location="cpu", weights_only=True)
    return {**raw["state_dict"], **{f"ema.{k}": v for k, v in raw["vlga_ema"].items()}}


def test_resume_matches_uninterrupted(workdir):
    # Two steps an epoch: the epoch boundary is what the resume crosses, not the epoch's length.
    args = ["--config", "configs/geometry_stage.yaml", *fast("--trainer.limit_train_batches", "2",
                                                               "--trainer.limit_val_batches", "0")]
    straight = ["--trainer.logger.init_args.save_dir", "straight"]
    assert main(["fit", *args, "--trainer.max_epochs", "2", *straight]) == 0

    split = ["--trainer.logger.init_args.save_dir", "split"]
    assert main(["fit", *args, "--trainer.max_epochs", "1", *split]) == 0
    first = next(workdir.glob("split/geometry_stage/version_0/checkpoints/last.ckpt"))
    assert main(["fit", *args, "--trainer.max_epochs", "2", *split, "--ckpt_path", str(first)]) == 0

    a = final_weights(workdir / "straight/geometry_stage")
    b = final_weights(workdir / "split/geometry_stage")
    assert a.keys() == b.keys()
    moved = torch.load(first, map_location="cpu", weights_only=True)["state_dict"]
    assert any(not torch.equal(moved[k], a[k]) for k in moved)  # the second epoch really trained
    for k in a:
        torch.testing.assert_close(b[k], a[k], rtol=0, atol=1e-6, msg=k)
