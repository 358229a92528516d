"""Frozen parts loaded from their own files stay out of training checkpoints and come back on load."""

import torch
import yaml

from conftest import fast
from vlga.backbones.dvgt2 import DVGT2, DVGT2Config
from vlga.cli import main


def test_frozen_backbone_is_not_copied_into_checkpoints(workdir):
    torch.manual_seed(1)
    backbone = DVGT2(DVGT2Config.preset("tiny"))
    torch.save(backbone.state_dict(), workdir / "dvgt2_tiny.pt")
    cfg_path = workdir / "configs/model/tiny.yaml"
    cfg = yaml.safe_load(cfg_path.read_text())
    cfg["experts"]["geometry"]["config"]["backbone"]["weights"] = str(workdir / "dvgt2_tiny.pt")
    cfg_path.write_text(yaml.safe_dump(cfg, sort_keys=False))

    one_step = fast("--trainer.limit_train_batches", "1")  # what is saved and restored, not how long
    assert main(["fit", "--config", "configs/geometry_stage.yaml", *one_step]) == 0
    ckpt = next(workdir.glob("runs/geometry_stage/version_0/checkpoints/last.ckpt"))
    raw = torch.load(ckpt, map_location="cpu", weights_only=True)
    assert not any(".geometry.backbone." in k for k in raw["state_dict"])
    assert raw["vlga_external"] == {"policy.mot.experts.geometry.backbone.": str(workdir / "dvgt2_tiny.pt")}
    assert any(".geometry.layers." in k for k in raw["state_dict"])  # trained weights are all there

    # test and resume restore the left-out tensors from the backbone file; export writes them out in full
    # an explicit checkpoint: the command line's model arguments still apply (Lightning's own merge drops them)
    assert main(["test", "--config", "configs/geometry_stage.yaml", "--trainer.limit_test_batches", "1",
                 "--trainer.enable_progress_bar", "false", "--ckpt_path", str(ckpt),
                 "--model.report_dir", "reports"]) == 0
    assert (workdir / "reports" / "planning_metrics.json").is_file()
    assert main(["fit", "--config", "configs/geometry_stage.yaml", *one_step, "--trainer.max_epochs", "2",
                 "--ckpt_path", str(ckpt)]) == 0
    from safetensors.torch import load_file

    assert main(["export", "--ckpt", str(ckpt), "--out", "exported.safetensors"]) == 0
    weights = load_file("exported.safetensors")
    for k, v in backbone.state_dict().items():
        torch.testing.assert_close(weights[f"mot.experts.geometry.backbone.{k}"], v)


def test_checkpoint_from_another_backbone_file_is_refused(workdir, capsys):
    torch.save(DVGT2(DVGT2Config.preset("tiny")).state_dict(), workdir / "a.pt")
    torch.save(DVGT2(DVGT2Config.preset("tiny")).state_dict(), workdir / "b.pt")
    cfg_path = workdir / "configs/model/tiny.yaml"
    text = cfg_path.read_text()
    cfg_path.write_text(text.replace("config: {preset: tiny}}", f"config: {{preset: tiny}}, weights: {workdir / 'a.pt'}}}"))
    assert main(["fit", "--config", "configs/geometry_stage.yaml", *fast()]) == 0
    cfg_path.write_text(text.replace("config: {preset: tiny}}", f"config: {{preset: tiny}}, weights: {workdir / 'b.pt'}}}"))
    assert main(["test", "--config", "configs/geometry_stage.yaml", "--trainer.limit_test_batches", "1",
                 "--trainer.enable_progress_bar", "false"]) == 2
    assert "loads it from" in capsys.readouterr().err
