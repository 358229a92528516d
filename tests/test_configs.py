"""litgpt-style: every YAML under configs/ loads and validates; real-size models build on the meta device
with the published sizes and the paper's token counts."""

import dataclasses
from pathlib import Path

import pytest
import torch
import yaml

from vlga.config import from_dict
from vlga.policy import PolicyConfig, VLGAPolicy, load_policy_config

CONFIGS = Path(__file__).parents[1] / "configs"
STAGES = sorted(p.name for p in CONFIGS.glob("*_stage.yaml"))
MODELS = sorted(p.name for p in (CONFIGS / "model").glob("*.yaml") if p.name.startswith(("tiny", "small", "vlga_")))
OVERLAYS = sorted(str(p.relative_to(CONFIGS)) for d in ("nuscenes", "bench2drive", "ablation")
                  for p in (CONFIGS / d).glob("*.yaml"))
AGENTS = sorted(str(p.relative_to(CONFIGS)) for p in (CONFIGS / "agents").glob("*.yaml"))


def test_every_yaml_is_covered():
    covered = set(STAGES) | {f"model/{m}" for m in MODELS} | set(OVERLAYS) | set(AGENTS)
    covered |= {"from_baseline.yaml", "data/demo.yaml", "data/nuscenes.yaml", "data/bench2drive.yaml",
                "geometry_world.yaml", "gnss_noise.yaml", "positive_control.yaml"}
    every = {str(p.relative_to(CONFIGS)) for p in CONFIGS.rglob("*.yaml")}
    assert every <= covered, f"configs without a validating test: {sorted(every - covered)}"


@pytest.mark.parametrize("agent", AGENTS)
def test_agent_config_validates_and_names_the_demo_run(agent):
    from vlga.closed_loop.config import load_agent_config

    cfg = load_agent_config(CONFIGS / agent)
    # Run from the repository root, the demo chain's joint stage writes runs/joint_stage.
    joint = parse_only(["--config", str(CONFIGS / "joint_stage.yaml")]).trainer.logger.init_args
    assert Path(cfg.checkpoint).resolve() == (CONFIGS.parent / joint.save_dir / joint.name).resolve()
    assert cfg.rig == "synth" and cfg.device == "cpu"


def parse_only(args: list[str]):
    """LightningCLI's own parser and validation, without instantiating anything."""
    from lightning.pytorch.cli import LightningCLI

    from vlga.cli import add_arguments
    from vlga.data.sample_datamodule import SampleDataModule
    from vlga.training.module import VLGAModule

    class ParseOnly(LightningCLI):
        def add_arguments_to_parser(self, parser):
            add_arguments(parser)

        def instantiate_classes(self):
            pass

    return ParseOnly(VLGAModule, SampleDataModule, subclass_mode_data=True, args=args, run=False,
                     parser_kwargs={"exit_on_error": False}).config


def test_ablation_data_is_the_geometry_world_with_hundreds_of_val_samples_of_every_kind():
    from vlga.data.synth.world import KINDS, METRIC_KINDS
    from vlga.data.synth.writer import scene_scenario, synth_config

    world_kinds = set(KINDS + METRIC_KINDS)  # every kind but the positive control's debris ones
    cfg = parse_only(["--config", str(CONFIGS / "joint_stage.yaml"), "--config", str(CONFIGS / "geometry_world.yaml")])
    assert cfg.data.init_args.batch_size == 4  # the stage's own
    synth = synth_config(cfg.data.init_args.synth)
    assert synth.obstacle_scale == (0.5, 2.0) and synth.random_layout and set(synth.kinds) == world_kinds
    assert synth.val_scenes * synth.keyframes_per_scene >= 300
    n_train = synth.num_scenes - synth.val_scenes
    for split in (range(n_train), range(n_train, synth.num_scenes)):
        assert {scene_scenario(synth, i).kind for i in split} == world_kinds


def test_positive_control_overlay_sets_the_collision_categories_on_every_stage():
    for stage in STAGES:
        cfg = parse_only(["--config", str(CONFIGS / stage), "--config", str(CONFIGS / "positive_control.yaml")])
        assert cfg.data.init_args.collision_categories == ["movable_object.debris"]
        assert "debris_stop_or_go" in cfg.data.init_args.synth["kinds"]


@pytest.mark.parametrize("stage", STAGES)
def test_stage_config_validates(stage):
    cfg = parse_only(["--config", str(CONFIGS / stage)])
    assert cfg.model.stage.loss_weights and cfg.model.stage.trainable


@pytest.mark.parametrize("overlay", OVERLAYS)
def test_overlay_validates_on_its_stage(overlay):
    text = (CONFIGS / overlay).read_text()
    stage = next(s for s in STAGES if s.removesuffix("_stage.yaml") in Path(overlay).stem) \
        if overlay.startswith(("nuscenes", "bench2drive")) else "joint_stage.yaml"
    assert "configs/" + stage in text or overlay.startswith("ablation"), f"{overlay} should name its stage"
    parse_only(["--config", str(CONFIGS / stage), "--config", str(CONFIGS / overlay)])


def test_gnss_noise_overlay_trains_the_joint_stage_with_the_harness_sigma():
    from vlga.conventions.gnss import GNSS_NOISE_STD_DEG

    cfg = parse_only(["--config", str(CONFIGS / "joint_stage.yaml"), "--config", str(CONFIGS / "gnss_noise.yaml")])
    assert cfg.data.init_args.past_gnss_noise_deg == GNSS_NOISE_STD_DEG
    assert cfg.trainer.logger.init_args.name == "joint_stage_gnss_noise"  # its own runs, not the plain joint's


def test_tiny_builds_and_matches_its_policy_schema():
    policy = VLGAPolicy(load_policy_config(str(CONFIGS / "model/tiny.yaml")))
    assert list(policy.experts) == ["understanding", "perception", "geometry", "action"]


def meta_policy(name: str) -> VLGAPolicy:
    data = yaml.safe_load((CONFIGS / "model" / name).read_text())
    for spec in data["experts"].values():  # architecture only: no weight files on this machine
        spec["config"].pop("checkpoint", None)
        spec["config"].get("backbone", {}).pop("weights", None)
    with torch.device("meta"):
        return VLGAPolicy(from_dict(PolicyConfig, data, name))


def count(module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.mark.parametrize("name, qwen_total, text_hidden, vocab_matrices",
                         [("vlga_base.yaml", 2_127_532_032, 2048, 1), ("vlga_large.yaml", 8_767_123_696, 4096, 2)])
def test_real_sizes_on_meta_device(name, qwen_total, text_hidden, vocab_matrices):
    policy = meta_policy(name)
    u, g = policy.experts["understanding"], policy.experts["geometry"]
    # Published Qwen3-VL-2B / 8B-Instruct totals (vision tower + text decoder + head), exactly, less the
    # vocabulary rows UniDriveVLA's resize to its tokenizer drops (151,936 padded rows -> 151,669 tokens + 6 view
    # tokens) from the token embedding and, where it is not tied to it (8B), from the LM head.
    dropped_rows = 151_936 - u.config.vocab_size
    assert dropped_rows == 261
    assert count(u) == qwen_total - dropped_rows * text_hidden * vocab_matrices
    # Published DVGT-2 aggregator + DINOv3 ViT-L/16 encoder (its heads are not used by VLGA).
    assert count(g.backbone) == 1_210_261_504
    assert u.config.hidden_size == text_hidden == g.config.hidden_size  # G sized to d_VLM (App. A)


def test_paper_token_counts_at_960x544():
    policy = meta_policy("vlga_base.yaml")
    vision = policy.experts["understanding"].config.vision
    merge = vision.patch_size * vision.spatial_merge_size
    assert 6 * (544 // merge) * (960 // merge) == 6 * 510
    geo = policy.experts["geometry"]
    patches = 6 * (544 // geo.backbone.patch_size) * (960 // geo.backbone.patch_size)
    assert patches == 12_240 and patches // geo.config.unshuffle ** 2 == 3_060


def test_privileged_geometry_model_is_the_tiny_model_with_the_oracle_g():
    tiny, oracle = (load_policy_config(CONFIGS / f"model/{m}.yaml") for m in ("tiny", "tiny_privileged_geometry"))
    assert oracle.experts["geometry"].type == "privileged_geometry"
    oracle.experts["geometry"] = dataclasses.replace(oracle.experts["geometry"], type="geometry")
    assert oracle == tiny
