"""The default synthetic world is the one ba95070's generator wrote (golden/synth_default_world.json): every
recorded closed-loop route and demo result rests on it, so the opt-in world must not move a random draw."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from generate_synth_golden import WORLDS, scene_record, tables_record

import vlga.data.synth as synth_cli
from vlga.cli_args import UsageError
from vlga.data.datamodule import NuScenesDataModule
from vlga.data.synth import SynthConfig, generate
from vlga.data.synth.world import KINDS
from vlga.data.synth.writer import scene_scenario, synth_config
from vlga.sim.routes import make_route

GOLDEN = json.loads((Path(__file__).parent / "golden" / "synth_default_world.json").read_text())
DEMO_YAML = Path(__file__).parents[2] / "configs" / "data" / "demo.yaml"


def _exact(record: dict) -> dict:
    """A scene record without its road geometry (cumulative sums of cos / sin: compared to 1e-9)."""
    return {k: v for k, v in json.loads(json.dumps(record)).items() if not k.startswith("road_end")}


@pytest.mark.parametrize("world", range(len(WORLDS)))
def test_default_scenes_draw_what_the_original_generator_drew(world):
    golden = GOLDEN["worlds"][world]
    config = SynthConfig(num_scenes=len(golden["scenes"]), keyframes_per_scene=golden["keyframes"],
                         seed=golden["seed"])
    for index, want in enumerate(golden["scenes"]):
        for scenario in (scene_scenario(config, index),
                         make_route(index, golden["seed"], golden["keyframes"]).scenario):
            got = scene_record(scenario)
            assert _exact(got) == _exact(want), f"scene {index}"
            np.testing.assert_allclose(got["road_end_xy"], want["road_end_xy"], rtol=0, atol=1e-9)
            assert got["road_end_heading"] == pytest.approx(want["road_end_heading"], abs=1e-12)


def test_default_set_writes_the_original_tables(tmp_path):
    got = tables_record(generate(tmp_path / "set", SynthConfig(**GOLDEN["tables_config"])))
    want = GOLDEN["tables"]
    assert got["scene"] == want["scene"]
    for table in ("ego_pose", "sample_annotation"):
        assert [row[0] for row in got[table]] == [row[0] for row in want[table]]  # same rows, same order
        for g, w in zip(got[table], want[table], strict=True):
            np.testing.assert_allclose(np.concatenate([np.ravel(v) for v in g[1:]]),
                                       np.concatenate([np.ravel(v) for v in w[1:]]), rtol=0, atol=1e-9)


def test_defaults_are_the_five_kinds_with_fixed_sizes():
    default = SynthConfig()
    assert default.kinds == KINDS == ("curve_left", "stop", "curve_right", "swerve", "follow")
    assert default.obstacle_scale is None and default.random_layout is False
    assert synth_config(None) == synth_config({}) == default
    # configs/data/demo.yaml names no synth block: the datamodule builds the default world.
    assert "synth" not in yaml.safe_load(DEMO_YAML.read_text())
    assert NuScenesDataModule(**yaml.safe_load(DEMO_YAML.read_text())).synth == default
    cars = {tuple(a.size_wlh) for i in range(10) for a in scene_scenario(default, i).agents
            if a.category == "vehicle.car"}
    trucks = {tuple(a.size_wlh) for i in range(10) for a in scene_scenario(default, i).agents
              if a.category == "vehicle.truck"}
    assert cars == {(1.9, 4.5, 1.6)} and trucks == {(2.5, 7.5, 3.0)}


def test_every_field_feeds_the_cache_key():
    default = SynthConfig()
    keys = {default.key(), SynthConfig(kinds=("stop", "nudge")).key(), SynthConfig(obstacle_scale=(0.5, 2)).key(),
            SynthConfig(random_layout=True).key()}
    assert len(keys) == 4
    assert SynthConfig(kinds=["stop"], obstacle_scale=[1, 2]) == SynthConfig(kinds=("stop",), obstacle_scale=(1.0, 2.0))


@pytest.mark.parametrize(("fields", "message"), [
    ({"num_scene": 3}, "data.synth: unknown key 'num_scene'"),
    ({"kinds": ["stop", "zigzag"]}, "data.synth.kinds: unknown kind 'zigzag'"),
    ({"kinds": "nudge"}, "data.synth.kinds: expected a list of kinds"),
    ({"kinds": []}, "data.synth.kinds: empty"),
    ({"obstacle_scale": [2.0, 0.5]}, "data.synth.obstacle_scale: expected"),
    ({"obstacle_scale": "big"}, "data.synth.obstacle_scale: expected"),
    ({"random_layout": "yes"}, "data.synth.random_layout: expected bool"),
])
def test_bad_synth_block_fails_in_one_line_naming_the_key(fields, message):
    with pytest.raises(ValueError, match=message) as failure:
        NuScenesDataModule(synth=fields)
    assert "\n" not in str(failure.value)


def test_vlga_synth_flags_map_onto_the_config(monkeypatch, tmp_path):
    written = []
    monkeypatch.setattr(synth_cli, "generate", lambda out, config: written.append(config))
    synth_cli.main(["--out", str(tmp_path)])
    assert written.pop() == SynthConfig()
    synth_cli.main(["--out", str(tmp_path), "--scenes", "12", "--kinds", "nudge", "stop_or_go",
                    "--obstacle-scale", "0.5", "2", "--random-layout"])
    assert written.pop() == SynthConfig(num_scenes=12, val_scenes=3, kinds=("nudge", "stop_or_go"),
                                        obstacle_scale=(0.5, 2.0), random_layout=True)
    with pytest.raises(UsageError, match="--kinds: invalid choice: 'zigzag'"):
        synth_cli.main(["--out", str(tmp_path), "--kinds", "zigzag"])
