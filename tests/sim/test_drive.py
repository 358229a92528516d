"""`vlga drive` end to end: deterministic runs, the leaderboard schema `vlga b2d-score` reads, videos, and a
closed-loop smoke test of VLGAAgent with the tiny model."""

import json
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from vlga.checkpoints import export_safetensors
from vlga.cli import main
from vlga.policy import VLGAPolicy, load_policy_config
from vlga.sim.drive import drive, success
from vlga.sim.routes import make_route, route_scenes

CONFIGS = Path(__file__).parents[2] / "configs"


def _without_wall_clock(data):
    """Results minus what measures the machine rather than the drive."""
    records = []
    for r in data["_checkpoint"]["records"]:
        meta = {k: v for k, v in r["meta"].items() if k not in ("duration_system", "run_step_ms")}
        records.append({**r, "meta": meta})
    return records


def test_runs_are_deterministic_per_seed(tmp_path):
    def run(seed, name):
        return drive("constant-velocity", 2, seed=seed, keyframes=8, out=tmp_path / name, progress=False,
                     max_ticks=150)

    a, b = run(4, "a"), run(4, "b")
    assert _without_wall_clock(a) == _without_wall_clock(b)
    for r in a["_checkpoint"]["records"]:
        name = f"{r['save_name']}/metric_info.json"
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text()
    other = run(5, "c")
    assert _without_wall_clock(other) != _without_wall_clock(a)
    assert make_route(0, 4, 8).scenario != make_route(0, 5, 8).scenario


def _b2d_score(tmp_path, *args):
    """`vlga b2d-score` on drive output, its Tab. 3 figures as it writes them with --json."""
    assert main(["b2d-score", *map(str, args), "--json", str(tmp_path / "scores.json")]) == 0
    return json.loads((tmp_path / "scores.json").read_text())["tab3"]


def test_b2d_score_reads_drive_output_unchanged(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["drive", "--agent", "privileged", "--routes", "3", "--keyframes", "8", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    data = json.loads((out / "results.json").read_text())
    records = data["_checkpoint"]["records"]
    assert data["entry_status"] == "Finished" and data["_checkpoint"]["progress"] == [3, 3]
    # held out by default: scenes synth-0023 ... past the demo set's 23, and the output says so
    assert [r["route_id"] for r in records] == [f"RouteScenario_{23 + i}_rep0" for i in range(3)]
    assert data["vlga_route_set"]["scenes"] == ["synth-0023", "synth-0024", "synth-0025"]
    assert not data["vlga_route_set"]["training_routes"] and "held-out routes" in printed
    for r in records:
        assert set(r["scores"]) == {"score_route", "score_penalty", "score_composed"}
        assert r["scores"]["score_composed"] == pytest.approx(r["scores"]["score_route"] * r["scores"]["score_penalty"])
    gr = data["_checkpoint"]["global_record"]
    ds = sum(r["scores"]["score_composed"] for r in records) / 3
    assert gr["scores_mean"]["score_composed"] == pytest.approx(ds, abs=1e-6)
    assert data["labels"][0] == "Avg. driving score" and float(data["values"][0]) == gr["scores_mean"]["score_composed"]

    tab3 = _b2d_score(tmp_path, out / "results.json", "--total-routes", "3", "--metric-dir", out)
    assert tab3["Driving Score"] == pytest.approx(ds, abs=1e-6)
    assert tab3["Success Rate (%)"] == pytest.approx(100.0 * sum(map(success, records)) / 3, abs=1e-6)
    assert f"Driving Score {ds:.2f}" in printed  # vlga drive's own summary agrees
    # Efficiency from the minimum-speed messages, Comfortness from the metric_info.json files.
    assert tab3["Efficiency"] is not None and 0.0 <= tab3["Comfortness"] <= 100.0


def test_default_routes_are_held_out_from_every_demo_split(tmp_path, capsys):
    """The demo set's own splits (its splits.json, train and val) against the scenes `vlga drive` drives."""
    from vlga.data.synth.cache import demo_root
    from vlga.data.synth.writer import SynthConfig, scene_scenario

    splits = json.loads((demo_root() / "v1.0-mini" / "splits.json").read_text())
    demo_scenes = set(splits["train"]) | set(splits["val"])
    assert "synth-0000" in splits["train"] and len(demo_scenes) == SynthConfig().num_scenes
    held_out = [f"synth-{i:04d}" for i in route_scenes(40)]
    assert not demo_scenes & set(held_out)
    # the worlds too, not just the names: no held-out route is a demo scene's world
    demo = SynthConfig()
    worlds = [pickle.dumps(scene_scenario(demo, i)) for i in range(demo.num_scenes)]  # arrays and all

    def world(i):
        return pickle.dumps(make_route(i, demo.seed, demo.keyframes_per_scene).scenario)

    assert world(5) == worlds[5]  # the comparison can match
    assert not {world(i) for i in route_scenes(10)} & set(worlds)
    # --training-routes drives the demo set's training scenes, and says so loudly
    assert [f"synth-{i:04d}" for i in route_scenes(3, training=True)] == splits["train"][:3]
    out = tmp_path / "train"
    assert main(["drive", "--agent", "constant-velocity", "--routes", "1", "--keyframes", "3", "--training-routes",
                 "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["vlga_route_set"]["training_routes"] and data["vlga_route_set"]["scenes"] == ["synth-0000"]
    assert data["_checkpoint"]["records"][0]["route_id"] == "RouteScenario_0_rep0"
    assert "TRAINING ROUTES" in capsys.readouterr().out


def test_video_has_a_frame_per_tick(tmp_path):
    out = tmp_path / "run"
    data = drive("privileged", 1, seed=0, keyframes=3, out=out, video=True, progress=False)
    record = data["_checkpoint"]["records"][0]
    video = cv2.VideoCapture(str(out / record["save_name"] / "video.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == record["meta"]["ticks"]
    ok, frame = video.read()
    assert ok and frame.shape == (448, 1200 + 448, 3) and frame.std() > 10


def test_bad_agent_or_existing_results_fail_with_one_line(tmp_path, capsys):
    assert main(["drive", "--agent", "nonexistent.yaml", "--routes", "1", "--out", str(tmp_path)]) == 2
    assert "nonexistent.yaml" in capsys.readouterr().err
    (tmp_path / "results.json").write_text("keep me")
    assert main(["drive", "--agent", "privileged", "--routes", "1", "--out", str(tmp_path)]) == 2
    assert "results.json: results are already there" in capsys.readouterr().err
    assert (tmp_path / "results.json").read_text() == "keep me"


@pytest.fixture(scope="module")
def tiny_agent_config(tmp_path_factory):
    """A VLGAAgent config for the tiny model (random weights, exported), seeing the synthetic rig."""
    root = tmp_path_factory.mktemp("tiny_agent")
    torch.manual_seed(0)
    export_safetensors(VLGAPolicy(load_policy_config(str(CONFIGS / "model/tiny.yaml"))), root / "tiny.safetensors")
    path = root / "agent.yaml"
    path.write_text(f"checkpoint: tiny.safetensors\nplanner_config: {CONFIGS / 'model/tiny.yaml'}\nrig: synth\n"
                    "image_size: [96, 192]\njpeg_quality: 90\ndevice: cpu\ndtype: float32\n")
    return path


def test_closed_loop_smoke_vlga_agent_with_the_tiny_model(tmp_path, tiny_agent_config):
    out = tmp_path / "run"
    assert main(["drive", "--agent", str(tiny_agent_config), "--routes", "2", "--keyframes", "3",
                 "--max-ticks", "6", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["sensors"].count("carla_camera") == 6 and "carla_gnss" in data["sensors"]
    assert data["vlga_privileged"] is None  # tiny.yaml's G reads the cameras: no ray is cast for it
    for record in data["_checkpoint"]["records"]:
        assert 1 <= record["meta"]["ticks"] <= 6 and record["meta"]["run_step_ms"]["median"] > 0
        assert record["status"] in ("Completed", "Perfect", "Failed - TickRuntime") or record["status"].startswith(
            "Failed - Agent")
        assert not record["status"].endswith("crashed")
        states = json.loads((out / record["save_name"] / "metric_info.json").read_text())
        assert all(np.isfinite(v).all() for s in states.values() for v in s.values())
    assert _b2d_score(tmp_path, out / "results.json", "--total-routes", "2")["Driving Score"] == pytest.approx(
        sum(r["scores"]["score_composed"] for r in data["_checkpoint"]["records"]) / 2, abs=1e-6)


def test_the_oracle_drives_the_positive_control_world_on_the_simulators_gt_pointmap(tmp_path, capfd):
    """The ablation's oracle row (tiny_privileged_geometry, random weights) drives a held-out route of the
    positive-control world; its results say it read the privileged pointmap."""
    root = tmp_path / "oracle"
    root.mkdir()
    model = CONFIGS / "model/tiny_privileged_geometry.yaml"
    torch.manual_seed(0)
    export_safetensors(VLGAPolicy(load_policy_config(str(model))), root / "oracle.safetensors")
    agent = root / "agent.yaml"
    agent.write_text(f"checkpoint: oracle.safetensors\nplanner_config: {model}\nrig: synth\nimage_size: [96, 192]\n"
                     "jpeg_quality: 90\ndevice: cpu\ndtype: float32\n")
    out = tmp_path / "run"
    assert main(["drive", "--agent", str(agent), "--routes", "1", "--keyframes", "3", "--max-ticks", "3",
                 "--world", str(CONFIGS / "positive_control.yaml"), "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    record = data["_checkpoint"]["records"][0]
    assert record["meta"]["ticks"] == 3 and not record["status"].endswith("crashed")
    assert "GT LiDAR pointmap" in data["vlga_privileged"] and record["meta"]["privileged"] == data["vlga_privileged"]
    printed = capfd.readouterr()
    assert "PRIVILEGED agent" in printed.out and "gt lidar" in printed.err and "gt projection" in printed.err
