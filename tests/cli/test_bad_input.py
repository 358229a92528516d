"""Bad input to every `vlga` command, tried as a new user would: exit status 2, one `error:` line naming the
file or key, no traceback, and every input file left byte for byte as it was."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import logging
import math
import shutil
import sys
from pathlib import Path

import cv2
import lightning.pytorch  # noqa: F401 - its log handlers made now, on the session's stderr, not a test's
import numpy as np
import pytest
import torch

from vlga.cli import main

pytestmark = pytest.mark.long


def _mini_dataset_class():
    """tests/data's hand-built nuScenes writer, loaded by path: putting tests/data on sys.path would shadow
    the other test directories' conftest modules."""
    path = Path(__file__).parents[1] / "data" / "nuscenes_minimal.py"
    spec = importlib.util.spec_from_file_location("nuscenes_minimal", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.MiniDataset


MiniDataset = _mini_dataset_class()

CONFIGS = Path(__file__).parents[2] / "configs"
TABLES = "v1.0-mini"


def snapshot(*roots: Path) -> dict[str, str]:
    """Path -> sha256 of every file under ``roots`` (what 'inputs unchanged' compares)."""
    out = {}
    for root in roots:
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        out.update({str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files})
    return out


def fails(capsys, argv: list[str], named: str, *inputs: Path) -> str:
    """Run ``vlga argv``: exit 2, one error line (the last line on stderr) naming ``named``, inputs unchanged."""
    before = snapshot(*inputs)
    # Lightning's log handlers write to the stderr they were made with: point them at this test's for the
    # call, and back afterwards (this stream is closed when the test ends).
    handlers = [h for name in ("lightning.pytorch", "lightning.fabric") for h in logging.getLogger(name).handlers
                if type(h) is logging.StreamHandler]
    streams = [h.stream for h in handlers]
    capsys.readouterr()
    try:
        for handler in handlers:
            handler.stream = sys.stderr  # not setStream: it would flush the old one
        code = main(argv)
    finally:
        for handler, stream in zip(handlers, streams):
            handler.stream = stream
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert code == 2, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], err[-3000:]
    assert named in errors[0], errors[0]
    assert snapshot(*inputs) == before
    return errors[0]


# --- nuScenes tables and sensor files, through `vlga prepare` ---------------------------------------------
@pytest.fixture
def mini(tmp_path):
    data = MiniDataset(tmp_path / "nuscenes", lambda t: (0.0, 2.0 * t, math.pi / 2), num_keyframes=2)
    data.write()
    return data


def prepare(capsys, mini, named: str, *extra: str) -> str:
    out = mini.root.parent / "prepared"
    message = fails(capsys, ["prepare", "--root", str(mini.root), "--version", TABLES, "--out", str(out),
                             "--image-size", "40", "50", "--num-sweeps", "1", "--no-progress", *extra],
                    named, mini.root)
    assert not (out / "manifest.json").exists()  # nothing that looks like a complete prepared set
    return message


def edit_table(mini, name: str, edit) -> None:
    path = mini.root / TABLES / f"{name}.json"
    rows = json.loads(path.read_text())
    edit(rows)
    path.write_text(json.dumps(rows))


def test_clean_mini_set_prepares(mini, tmp_path, capsys):
    """The control: the unedited set passes, so each failure below is the edit's."""
    assert main(["prepare", "--root", str(mini.root), "--version", TABLES, "--out", str(tmp_path / "ok"),
                 "--image-size", "40", "50", "--num-sweeps", "1", "--no-progress"]) == 0


def test_table_malformed_json(mini, capsys):
    path = mini.root / TABLES / "sample.json"
    path.write_text(path.read_text()[:-10])
    prepare(capsys, mini, "sample.json")


def test_table_missing(mini, capsys):
    (mini.root / TABLES / "ego_pose.json").unlink()
    prepare(capsys, mini, "ego_pose.json")


def test_table_not_a_list(mini, capsys):
    (mini.root / TABLES / "instance.json").write_text("{}")
    prepare(capsys, mini, "instance.json")


def test_record_missing_field(mini, capsys):
    edit_table(mini, "sample_data", lambda rows: rows[3].pop("filename"))
    assert "'filename'" in prepare(capsys, mini, "sample_data.json")


def test_dangling_ego_pose_token(mini, capsys):
    def dangle(rows):
        next(r for r in rows if r["is_key_frame"] and "CAM_BACK" in r["filename"])["ego_pose_token"] = "nowhere"
    edit_table(mini, "sample_data", dangle)
    assert "nowhere" in prepare(capsys, mini, "ego_pose.json")


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_ego_translation(mini, capsys, value):
    edit_table(mini, "ego_pose", lambda rows: rows[1]["translation"].__setitem__(0, value))
    message = prepare(capsys, mini, "ego_pose.json")
    assert "'translation'" in message and "finite" in message


def test_non_finite_calibration(mini, capsys):
    edit_table(mini, "calibrated_sensor", lambda rows: rows[0]["translation"].__setitem__(2, math.inf))
    assert "cs-lidar" in prepare(capsys, mini, "calibrated_sensor.json")


def test_zero_calibration_quaternion(mini, capsys):
    edit_table(mini, "calibrated_sensor", lambda rows: rows[2].__setitem__("rotation", [0, 0, 0, 0]))
    assert "zero quaternion" in prepare(capsys, mini, "calibrated_sensor.json")


def test_unknown_version(mini, capsys):
    fails(capsys, ["prepare", "--root", str(mini.root), "--version", "v9.9-nope", "--out",
                   str(mini.root.parent / "o"), "--no-progress"], "v9.9-nope", mini.root)


def lidar(mini, index: int = 0) -> Path:
    return mini.root / mini.lidar[index]["filename"]


def test_lidar_missing(mini, capsys):
    lidar(mini).unlink()
    prepare(capsys, mini, mini.lidar[0]["filename"])


def test_lidar_empty(mini, capsys):
    lidar(mini).write_bytes(b"")
    prepare(capsys, mini, mini.lidar[0]["filename"])


@pytest.mark.parametrize("size", [1001, 1003, 1004])
def test_lidar_truncated(mini, capsys, size):
    """1,001 bytes read as 250 float32 = 50 whole points before the byte length was checked."""
    np.ones((60, 5), "<f4").tofile(lidar(mini))
    with lidar(mini).open("r+b") as f:
        f.truncate(size)
    assert f"{size} bytes" in prepare(capsys, mini, mini.lidar[0]["filename"])


def test_lidar_sweep_truncated(mini, capsys):
    sweep = next(i for i, r in enumerate(mini.lidar) if not r["is_key_frame"])
    np.ones((10, 5), "<f4").tofile(lidar(mini, sweep))
    with lidar(mini, sweep).open("r+b") as f:
        f.truncate(199)
    prepare(capsys, mini, mini.lidar[sweep]["filename"])


def test_lidar_nan_points(mini, capsys):
    points = np.ones((8, 5), "<f4")
    points[5, 1] = np.nan
    points.tofile(lidar(mini))
    assert "point 5" in prepare(capsys, mini, mini.lidar[0]["filename"])


def test_jpeg_missing(mini, capsys):
    (mini.root / "samples/CAM_BACK/1.jpg").unlink()
    prepare(capsys, mini, "CAM_BACK/1.jpg")


def test_jpeg_truncated(mini, capsys):
    path = mini.root / "samples/CAM_FRONT/0.jpg"
    _, jpeg = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (80, 100, 3), np.uint8))
    path.write_bytes(jpeg.tobytes()[: len(jpeg) // 2])
    assert "truncated" in prepare(capsys, mini, "CAM_FRONT/0.jpg")


def test_jpeg_not_an_image(mini, capsys):
    (mini.root / "samples/CAM_FRONT_LEFT/1.jpg").write_text("<html>404 Not Found</html>")
    prepare(capsys, mini, "CAM_FRONT_LEFT/1.jpg")


def test_jpeg_wrong_size(mini, capsys):
    cv2.imwrite(str(mini.root / "samples/CAM_BACK_LEFT/0.jpg"), np.zeros((60, 100, 3), np.uint8))
    assert "100x60" in prepare(capsys, mini, "CAM_BACK_LEFT/0.jpg")


def test_prepare_out_is_a_file(mini, capsys):
    out = mini.root.parent / "taken.txt"
    out.write_text("mine")
    fails(capsys, ["prepare", "--root", str(mini.root), "--version", TABLES, "--out", str(out)],
          "taken.txt", mini.root, out)


def test_prepare_refuses_another_prepared_set_without_force(mini, tmp_path, capsys):
    out = tmp_path / "prepared"
    args = ["prepare", "--root", str(mini.root), "--version", TABLES, "--out", str(out), "--no-progress",
            "--image-size", "40", "50"]
    assert main([*args, "--num-sweeps", "1"]) == 0
    fails(capsys, [*args, "--num-sweeps", "0"], "manifest.json", mini.root, out)
    assert main([*args, "--num-sweeps", "0", "--force"]) == 0
    assert json.loads((out / "manifest.json").read_text())["config"]["num_sweeps"] == 0


def test_usage_error_is_one_line(tmp_path, capsys):
    assert "--out" in fails(capsys, ["prepare", "--workers", "2"], "vlga prepare")


def test_unknown_command(capsys):
    fails(capsys, ["frobnicate"], "frobnicate")


# --- configs ------------------------------------------------------------------------------------------
@pytest.fixture
def workdir(tmp_path, monkeypatch):
    shutil.copytree(CONFIGS, tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_yaml_syntax_error_names_the_file(workdir, capsys):
    bad = workdir / "configs" / "broken.yaml"
    bad.write_text("model:\n  policy: [model/tiny.yaml\n")
    assert "line 3" in fails(capsys, ["fit", "--config", str(bad)], "broken.yaml", workdir / "configs")


def test_yaml_syntax_error_in_a_file_a_config_names(workdir, capsys):
    data = workdir / "configs" / "data" / "demo.yaml"
    data.write_text(data.read_text() + "image_size: [96, 192\n")
    fails(capsys, ["fit", *GEOMETRY], "data/demo.yaml", workdir / "configs")


def test_missing_config_file(workdir, capsys):
    fails(capsys, ["fit", "--config", "configs/nope.yaml"], "nope.yaml")


def test_unknown_expert_type(workdir, capsys):
    model = workdir / "configs" / "model" / "tiny.yaml"
    model.write_text(model.read_text().replace("type: geometry", "type: geometri", 1))
    fails(capsys, ["fit", "--config", "configs/geometry_stage.yaml"], "geometri", workdir / "configs")


def test_unknown_key(workdir, capsys):
    fails(capsys, ["fit", "--config", "configs/geometry_stage.yaml", "--model.optimizer.lrate", "1"], "lrate",
          workdir / "configs")


@pytest.mark.parametrize(("synth", "message"), [
    ("{num_scene: 3}", "data.synth: unknown key 'num_scene'"),
    ("{kinds: [stop, zigzag]}", "data.synth.kinds: unknown kind 'zigzag'"),
])
def test_bad_synth_block_names_its_key(workdir, capsys, synth, message):
    line = fails(capsys, ["fit", *GEOMETRY, "--data.synth", synth], message, workdir / "configs")
    assert line.startswith(f"error: {message}"), line


def test_stage_trainable_and_loss_weights_disagree(workdir, capsys):
    fails(capsys, ["fit", "--config", "configs/geometry_stage.yaml", "--model.stage.trainable", '["action.*"]'],
          "action", workdir / "configs")


# --- checkpoints ------------------------------------------------------------------------------------
FAST = ["--trainer.limit_val_batches", "0", "--trainer.enable_progress_bar", "false",
        "--trainer.enable_model_summary", "false"]


@pytest.fixture(scope="module")
def good_ckpt(tmp_path_factory) -> Path:
    """A real last.ckpt of one geometry-stage step."""
    work = tmp_path_factory.mktemp("good")
    shutil.copytree(CONFIGS, work / "configs")
    assert main(["fit", "--config", str(work / "configs/geometry_stage.yaml"), "--trainer.max_steps", "1", *FAST,
                 "--trainer.logger.init_args.save_dir", str(work / "runs")]) == 0
    return next(work.glob("runs/geometry_stage/version_0/checkpoints/last.ckpt"))


class _Payload:
    """Unpickling this runs code: it would create ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "executed"))


@pytest.fixture
def evil(tmp_path) -> tuple[Path, Path]:
    marker = tmp_path / "executed.txt"
    path = tmp_path / "evil.ckpt"
    torch.save({"state_dict": {}, "payload": _Payload(marker)}, path)
    return path, marker


GEOMETRY = ["--config", "configs/geometry_stage.yaml"]


@pytest.mark.parametrize("command", [
    ["fit", *GEOMETRY, "--ckpt_path", "{ckpt}"],
    ["test", *GEOMETRY, "--ckpt_path", "{ckpt}"],
    ["fit", *GEOMETRY, "--model.init_from", "{ckpt}"],
    ["export", "--ckpt", "{ckpt}", "--out", "x.safetensors"],
], ids=["fit-resume", "test", "init_from", "export"])
def test_pickle_payload_is_refused_and_never_runs(workdir, capsys, evil, command):
    path, marker = evil
    fails(capsys, [a.replace("{ckpt}", str(path)) for a in command], "evil.ckpt", path)
    assert not marker.exists()
    assert not (workdir / "x.safetensors").exists()


def test_test_with_no_draws(workdir, capsys):
    # `--draws K` is `--model.eval_draws K`: K keyed plans per sample.
    fails(capsys, ["test", *GEOMETRY, "--draws", "0"], "model.eval_draws: must be at least 1, got 0")


def test_resume_from_missing_checkpoint(workdir, capsys):
    fails(capsys, ["fit", *GEOMETRY, "--ckpt_path", "runs/nope.ckpt", *FAST], "nope.ckpt")


def test_resume_last_without_a_run(workdir, capsys):
    fails(capsys, ["fit", *GEOMETRY, "--ckpt_path", "last", *FAST], "runs")


def test_truncated_checkpoint(workdir, capsys, good_ckpt, tmp_path):
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(good_ckpt.read_bytes()[: good_ckpt.stat().st_size // 2])
    fails(capsys, ["fit", *GEOMETRY, "--ckpt_path", str(cut), *FAST], "cut.ckpt", cut)


def test_checkpoint_of_another_shape(workdir, capsys, good_ckpt, tmp_path):
    raw = torch.load(good_ckpt, map_location="cpu", weights_only=True)
    key = next(k for k in raw["state_dict"] if k.endswith("view_embed"))
    raw["state_dict"][key] = torch.zeros(7, 3)
    other = tmp_path / "other.ckpt"
    torch.save(raw, other)
    message = fails(capsys, ["test", *GEOMETRY, "--ckpt_path", str(other), "--trainer.limit_test_batches", "1",
                             "--trainer.enable_progress_bar", "false"], "view_embed", other)
    assert "other.ckpt" in message or "shape" in message


def test_export_onto_an_existing_file(workdir, capsys, good_ckpt):
    out = workdir / "policy.safetensors"
    out.write_bytes(b"someone else's weights")
    fails(capsys, ["export", "--ckpt", str(good_ckpt), "--out", str(out)], "policy.safetensors", out, good_ckpt)
    assert main(["export", "--ckpt", str(good_ckpt), "--out", str(out), "--force"]) == 0
    assert out.read_bytes() != b"someone else's weights"


def test_export_out_is_a_directory(workdir, capsys, good_ckpt):
    fails(capsys, ["export", "--ckpt", str(good_ckpt), "--out", str(workdir / "configs")], "configs",
          workdir / "configs")


def test_visualize_into_a_non_empty_directory(workdir, capsys):
    fails(capsys, ["visualize", *GEOMETRY, "--out", "configs"], "configs", workdir / "configs")


# --- the prepared store ---------------------------------------------------------------------------------
def test_prepared_file_changed_after_its_checksum(workdir, capsys):
    # A curving drive, so the action statistics have spread in x and y.
    mini = MiniDataset(workdir / "nuscenes", lambda t: (0.5 * math.sin(3 * t), 2 * t + t * t, math.pi / 2),
                       num_keyframes=9)
    mini.write()
    out = workdir / "prepared"
    assert main(["prepare", "--root", str(mini.root), "--version", TABLES, "--out", str(out), "--no-progress",
                 "--image-size", "96", "192", "--num-sweeps", "10"]) == 0
    victim = min((out / "samples").iterdir())
    data = bytearray(victim.read_bytes())
    data[-1] ^= 0xFF
    victim.write_bytes(bytes(data))
    fails(capsys, ["fit", *GEOMETRY, "--data.prepared_dir", str(out), "--data.train_split", "train",
                   "--data.val_split", "train", "--data.batch_size", "1", "--trainer.max_steps", "2", *FAST],
          victim.name, out)


# --- Bench2Drive results ------------------------------------------------------------------------------
def test_b2d_results_malformed(tmp_path, capsys):
    path = tmp_path / "result.json"
    path.write_text('{"_checkpoint": {"records": [')
    fails(capsys, ["b2d-score", str(path)], "result.json", path)


def test_b2d_results_missing_fields(tmp_path, capsys):
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"_checkpoint": {"records": [{"route_id": "RouteScenario_1_rep0"}]}}))
    fails(capsys, ["b2d-score", str(path)], "result.json", path)


def test_b2d_results_missing_file(tmp_path, capsys):
    fails(capsys, ["b2d-score", str(tmp_path / "absent.json")], "absent.json")


def test_b2d_json_output_not_overwritten(tmp_path, capsys):
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"_checkpoint": {"records": []}}))
    summary = tmp_path / "scores.json"
    summary.write_text("{}")
    fails(capsys, ["b2d-score", str(path), "--json", str(summary)], "scores.json", path, summary)


# --- closed-loop agent input ----------------------------------------------------------------------------
def sensors(height: int = 900, width: int = 1600) -> dict:
    from vlga.closed_loop.sensors import GNSS_ID, IMU_ID, SPEED_ID
    from vlga.conventions.rig import CAMERAS

    frames = {cam: (0, np.zeros((height, width, 4), np.uint8)) for cam in CAMERAS}
    return {**frames, GNSS_ID: (0, np.zeros(3)), IMU_ID: (0, np.zeros(7)), SPEED_ID: (0, {"speed": 0.0})}


def test_agent_input_missing_sensor():
    from vlga.closed_loop.sensors import read_sensors

    data = sensors()
    del data["CAM_BACK"]
    with pytest.raises(ValueError, match="CAM_BACK") as exc:
        read_sensors(data, (18, 32), 0)
    assert "\n" not in str(exc.value)


# --- closed loop and conversion commands -----------------------------------------------------------------
def test_drive_with_a_missing_agent_config(tmp_path, capsys):
    fails(capsys, ["drive", "--agent", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o"), "--routes", "1"],
          "nope.yaml")
    assert not (tmp_path / "o").exists()


def test_drive_with_no_routes(tmp_path, capsys):
    fails(capsys, ["drive", "--agent", "x", "--out", str(tmp_path / "o"), "--routes", "0"], "--routes")


def test_convert_unidrivevla_usage_error(capsys):
    fails(capsys, ["convert-unidrivevla", "--out", "o"], "vlga convert-unidrivevla")
