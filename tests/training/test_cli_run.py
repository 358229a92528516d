"""`vlga fit` → `vlga test` → `vlga export` on the embedded demo, as the README runs them."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from conftest import CONFIGS, fast
from vlga.cli import main

pytestmark = pytest.mark.long


@pytest.fixture(scope="module")
def fitted_once(tmp_path_factory) -> Path:
    """A run directory after `vlga fit` of the geometry stage (configs/ copied in, as :func:`workdir`'s),
    fitted once for this module; tests work on a copy (:func:`fitted`)."""
    root = tmp_path_factory.mktemp("fitted")
    shutil.copytree(CONFIGS, root / "configs")
    cwd = os.getcwd()
    os.chdir(root)
    try:
        assert main(["fit", "--config", "configs/geometry_stage.yaml", *fast()]) == 0
    finally:
        os.chdir(cwd)
    return root


@pytest.fixture
def fitted(fitted_once, tmp_path, monkeypatch) -> Path:
    """This test's own copy of :func:`fitted_once`, as the working directory."""
    work = tmp_path / "work"
    shutil.copytree(fitted_once, work)
    monkeypatch.chdir(work)
    return work


def vlga(*args: str) -> tuple[int, list[str]]:
    """Run the installed `vlga` as a user would; return its exit status and its error lines."""
    proc = subprocess.run([sys.executable, "-m", "vlga.cli", *args], capture_output=True, text=True, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    return proc.returncode, [line for line in proc.stderr.splitlines() if line.startswith("error:")]


def vlga_in_process(capsys, *args: str) -> tuple[int, list[str]]:
    """:func:`vlga` through :func:`main` in this process, for a config error: the console script's own
    exit status and stderr are :func:`test_bad_config_key_is_one_line`'s; an exception main lets through
    fails the test."""
    capsys.readouterr()
    code = main(list(args))
    err = capsys.readouterr().err
    assert "Traceback" not in err, err[-2000:]
    return code, [line for line in err.splitlines() if line.startswith("error:")]


def test_fit_test_export_round_trip(fitted, capsys):
    workdir = fitted
    ckpt = next(workdir.glob("runs/geometry_stage/version_*/checkpoints/last.ckpt"))
    raw = torch.load(ckpt, map_location="cpu", weights_only=True)  # nothing in it needs unpickling
    assert "vlga_ema" in raw and all(k.startswith("geometry.") for k in raw["vlga_ema"])

    # without a logger no run directory exists: the user's own config.yaml in the working directory stays
    (workdir / "config.yaml").write_text("mine: 1\n")
    assert main(["test", "--config", "configs/geometry_stage.yaml", "--trainer.limit_test_batches", "1",
                 "--trainer.enable_progress_bar", "false", "--trainer.logger", "false"]) == 0
    assert (workdir / "config.yaml").read_text() == "mine: 1\n"
    out = capsys.readouterr().out
    (used,) = [line.removeprefix("using checkpoint ") for line in out.splitlines() if line.startswith("using checkpoint")]
    assert (workdir / used).resolve() == ckpt.resolve()
    assert "with ego status" in out and "without ego status" in out
    report = json.loads((ckpt.parent / "planning_metrics.json").read_text())
    for setting in ("with ego status", "without ego status"):
        for protocol in ("stp3", "uniad"):
            assert set(report[setting][protocol]) >= {"L2_1s", "L2_2s", "L2_3s", "L2_avg", "col_avg"}
    assert (ckpt.parent / "planning_metrics.csv").exists()
    # the reference planners on the same samples, scored by PlanningMetrics here from the batch itself
    from vlga.data.datamodule import NuScenesDataModule
    from vlga.metrics.baselines import constant_velocity_plan
    from vlga.metrics import PlanningMetrics

    assert "| constant velocity | with ego status |" in out and "| standing still | without ego status |" in out
    dm = NuScenesDataModule(batch_size=2)
    dm.setup("test")
    batch = next(iter(dm.test_dataloader()))
    past_velocity = -batch["ego_past_traj"][:, -1] / 0.5 * batch["ego_past_mask"][:, -1:]
    for planner, setting, plan in [
            ("constant_velocity", "with ego status", constant_velocity_plan(batch["ego_velocity"])),
            ("constant_velocity", "without ego status", constant_velocity_plan(past_velocity)),
            ("standing_still", "with ego status", torch.zeros(2, 6, 2))]:
        for protocol in ("stp3", "uniad"):
            metric = PlanningMetrics(protocol)
            metric.update(plan, batch["ego_fut_traj"], batch["ego_fut_mask"], batch["occupancy"])
            expected = {k: float(v) for k, v in metric.compute().items()}
            assert report[planner][setting][protocol] == pytest.approx(expected), (planner, setting, protocol)
    # the demo's scenes name their kind: one val batch is one scene's samples
    (kind,) = report["per_kind"]["policy"]
    assert batch["scene_description"] == [f"synthetic {kind}"] * 2
    assert report["per_kind"]["policy"][kind] == {s: report[s] for s in ("with ego status", "without ego status")}
    samples = json.loads((ckpt.parent / "planning_samples.json").read_text())
    assert samples["sample_token"] == batch["sample_token"] and samples["kind"] == [kind, kind]

    exported = workdir / "policy.safetensors"
    assert main(["export", "--ckpt", str(ckpt.parent.parent), "--out", str(exported)]) == 0
    weights = load_file(str(exported))
    assert not any(".pointmap_decoder." in k for k in weights)  # training-only part is not exported
    assert any(k.startswith("mot.experts.geometry.layers.") for k in weights)
    # EMA weights are what gets exported
    name = next(iter(raw["vlga_ema"]))
    torch.testing.assert_close(weights[f"mot.experts.{name}"], raw["vlga_ema"][name])
    # the export plans exactly like the checkpoint it came from (EMA weights in both)
    from vlga.data.datamodule import NuScenesDataModule
    from vlga.closed_loop.planner import load_planner

    dm = NuScenesDataModule(batch_size=1)
    dm.setup("validate")
    batch = next(iter(dm.val_dataloader()))
    batch["action_noise"] = torch.randn(1, 6, 2, generator=torch.Generator().manual_seed(0))
    from_ckpt = load_planner(None, str(ckpt)).plan(batch, "sensors")
    from_export = load_planner("configs/model/tiny.yaml", str(exported)).plan(batch, "sensors")
    torch.testing.assert_close(from_export, from_ckpt)
    # an existing export is never overwritten
    before = exported.read_bytes()
    assert main(["export", "--ckpt", str(ckpt), "--out", str(exported)]) == 2
    assert exported.read_bytes() == before


def test_bad_config_key_is_one_line(workdir):
    code, err = vlga("fit", "--config", "configs/geometry_stage.yaml", "--model.loss_wieghts", "{}")
    assert code == 2 and len(err) == 1 and "loss_wieghts" in err[0]


@pytest.mark.parametrize(("typed", "message"), [
    ("percepton", "unknown expert 'percepton' (available: action, geometry, perception"),
    # The name UniDriveVLA's P had before it took the canonical one.
    ("unidrivevla_perception", "expert 'unidrivevla_perception' was renamed 'perception' (the paper's P;"),
])
def test_unknown_or_renamed_expert_is_one_line_naming_its_replacement(workdir, capsys, typed, message):
    cfg = workdir / "configs/model/tiny.yaml"
    text = cfg.read_text()
    assert "type: perception\n" in text
    cfg.write_text(text.replace("type: perception\n", f"type: {typed}\n"))
    code, err = vlga_in_process(capsys, "fit", "--config", "configs/geometry_stage.yaml", *fast())
    assert code == 2 and len(err) == 1, err
    assert message in err[0]


def test_bad_expert_config_key_is_one_line(workdir, capsys):
    cfg = workdir / "configs/model/tiny.yaml"
    cfg.write_text(cfg.read_text().replace("num_sample_steps: 10", "num_sampel_steps: 10"))
    code, err = vlga_in_process(capsys, "fit", "--config", "configs/geometry_stage.yaml", *fast())
    assert code == 2 and len(err) == 1 and "model.policy.experts.action.config: unknown key 'num_sampel_steps'" in err[0]


def test_predict_visualize_and_experts_after_fit(fitted, capsys):
    workdir = fitted
    assert main(["predict", "--config", "configs/geometry_stage.yaml", "--trainer.limit_predict_batches", "1",
                 "--trainer.enable_progress_bar", "false"]) == 0
    (pred,) = workdir.glob("runs/geometry_stage/version_0/checkpoints/predictions_rank0.json")
    rows = json.loads(pred.read_text())
    assert len(rows) == 2 and all(len(r["trajectory_gt"]) == 6 and len(r["trajectory_predicted"][0]) == 2
                                  for r in rows)

    assert main(["visualize", "--config", "configs/geometry_stage.yaml", "--out", "pictures", "--num", "1"]) == 0
    import cv2

    pngs = sorted((workdir / "pictures").rglob("*.png"))
    assert [p.name for p in pngs] == ["bev.png", "cameras.png", "panel.png"]
    assert all(cv2.imread(str(p)) is not None for p in pngs)

    capsys.readouterr()
    assert main(["experts"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert rows[0].split() == ["name", "origin", "target"]
    assert any(r.split()[:2] == ["geometry", "vlga"] for r in rows)
    capsys.readouterr()
    assert main(["backbones"]) == 0
    rows = capsys.readouterr().out.splitlines()
    assert rows[0].split() == ["name", "origin", "target"]
    assert any(r.split() == ["dvgt2", "vlga", "vlga.backbones.dvgt2.model:DVGT2"] for r in rows)
