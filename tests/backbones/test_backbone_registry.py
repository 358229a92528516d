"""Geometry backbones resolve through the vlga.backbones entry-point group like experts: the built-in DVGT-2,
a pip-installed plugin that a geometry stage trains with, and one-line failures naming the YAML key."""

import shutil
from pathlib import Path

import pytest
import torch
import yaml

from vlga import backbones, experts
from vlga.backbones import BackboneRegistryError, BackboneSpec, GeometryBackbone
from vlga.config import ConfigError

CONFIGS = Path(__file__).parents[2] / "configs"


def test_dvgt2_is_discovered_from_metadata_and_names_its_interface():
    (entry,) = [e for e in backbones.available() if e.name == "dvgt2"]
    assert entry.origin == "vlga" and entry.target == "vlga.backbones.dvgt2.model:DVGT2"
    model = backbones.build(BackboneSpec("dvgt2", {"preset": "tiny", "depth": 1}))
    assert isinstance(model, GeometryBackbone) and model.config.depth == 1 and model.config.embed_dim == 32
    assert (model.patch_size, model.feature_dim) == (16, 3 * 32)


def test_unknown_backbone_in_the_geometry_block_is_one_line_naming_the_key():
    with pytest.raises(ConfigError) as err:
        experts.build("geometry", "geometry", {"backbone": {"type": "vggt"}})
    msg = str(err.value)
    assert msg.startswith("model.policy.experts.geometry: unknown backbone 'vggt' (available: dvgt2")
    assert "vlga.backbones" in msg and "\n" not in msg


def test_bad_backbone_config_key_names_its_yaml_path():
    with pytest.raises(ConfigError, match=r"^model.policy.experts.geometry.config.backbone.config: unknown key 'dept'"):
        experts.build("geometry", "geometry", {"backbone": {"type": "dvgt2", "config": {"dept": 3}}})
    with pytest.raises(ConfigError, match=r"config.backbone.config.preset: unknown preset 'huge' \(available: full, tiny\)"):
        experts.build("geometry", "geometry", {"backbone": {"config": {"preset": "huge"}}})


def test_runtime_registration_is_checked_and_undone():
    with pytest.raises(BackboneRegistryError, match="already registered"):
        backbones.register("dvgt2", backbones.get("dvgt2"))
    with pytest.raises(BackboneRegistryError, match="not a subclass"):
        backbones.register("linear", torch.nn.Linear)


def test_geometry_stage_trains_with_a_plugin_backbone(with_plugin, tmp_path, monkeypatch):
    """The fixture package's backbone, named in the model YAML, feeds a geometry stage run by the CLI: the
    projector reading its features trains, the backbone itself stays frozen."""
    from vlga.cli import build_cli

    shutil.copytree(CONFIGS, tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "configs/model/tiny.yaml"
    tiny = yaml.safe_load(path.read_text())
    tiny["experts"]["geometry"]["config"]["backbone"] = {"type": "patch_linear", "config": {"preset": "tiny"}}
    path.write_text(yaml.safe_dump(tiny, sort_keys=False))
    cli = build_cli(["--config", "configs/geometry_stage.yaml", "--trainer.max_steps", "2",
                     "--trainer.limit_val_batches", "0", "--trainer.enable_progress_bar", "false",
                     "--trainer.enable_model_summary", "false"], run=False)
    geometry = cli.model.policy.experts["geometry"]
    assert type(geometry.backbone).__name__ == "PatchLinearBackbone"
    assert geometry.projector[0].in_features == 4 * 8  # unshuffle 2 of the preset's 8-d patches
    before = {n: p.detach().clone() for n, p in geometry.named_parameters()}
    cli.trainer.fit(cli.model, cli.datamodule)
    after = dict(geometry.named_parameters())
    assert not torch.equal(after["projector.0.weight"], before["projector.0.weight"])
    assert all(torch.equal(after[n], before[n]) for n in before if n.startswith("backbone."))
