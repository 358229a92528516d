"""`vlga ablate` on the embedded demo, a few steps per stage: the ablation.json layout, the tables with the
reference planners, the plot, a killed ablation resumed with its finished runs reused, and bad input."""

import json

import cv2
import pytest

from vlga.cli import build_cli, check_configs, main
from vlga.metrics import METRIC_KEYS
from vlga.training.ablation import ROWS, AblationConfig, run_ablation

#: One step per stage, no validation, 1 test batch of 2 (2 val samples; the joint stage's own batches are 4).
QUICK = ["--trainer.max_epochs", "1", "--trainer.limit_train_batches", "1", "--trainer.limit_val_batches", "0",
         "--trainer.limit_test_batches", "1", "--data.batch_size", "2", "--trainer.enable_progress_bar", "false",
         "--trainer.enable_model_summary", "false"]
SETTINGS = ("with ego status", "without ego status")


class Killed(Exception):
    pass


def _launcher(log, kill_at=None):
    """The CLI's own launcher, recording each command; raises Killed instead of running command ``kill_at``."""
    def launch(command):
        log.append(f"{command[0]} {command[command.index('--trainer.logger.init_args.name') + 1]}")
        if len(log) == kill_at:
            raise Killed
        check_configs(command[1:])
        build_cli(command)
    return launch


def _flat(m):
    return [v for per in m.values() for metrics in per.values() for v in metrics.values()]


def _assert_m(m):
    assert set(m) == set(SETTINGS)
    for per in m.values():
        assert set(per) == {"stp3", "uniad"} and all(set(v) == set(METRIC_KEYS) for v in per.values())


def test_ablation_layout_tables_plot_and_resume(workdir, capsys):
    cfg = AblationConfig(out=workdir / "abl", seeds=1, lightning_args=QUICK, resamples=200)
    first: list[str] = []
    # killed while evaluating the second row: baseline, geometry and the first row are finished
    with pytest.raises(Killed):
        run_ablation(cfg, _launcher(first, kill_at=6))
    assert [c.split()[0] for c in first] == ["fit", "fit", "fit", "test", "fit", "test"]
    second: list[str] = []
    document = run_ablation(cfg, _launcher(second))
    # the killed row continues from its own last.ckpt and is evaluated; nothing finished is run again
    assert [c.split()[0] for c in second] == ["fit", "test", "fit", "test"]
    out = capsys.readouterr().out
    assert "abl/seed_0/baseline: done, reused" in out and "abl/seed_0/geometry_no_pointmap: resuming" in out

    on_disk = json.loads((workdir / "abl/ablation.json").read_text())
    assert on_disk == json.loads(json.dumps(document))
    assert set(on_disk) >= {"rows", "constant_velocity", "per_kind", "wall_s", "machine"}
    assert list(on_disk["rows"]) == list(ROWS)
    for row, entry in on_disk["rows"].items():
        assert set(entry) == {"per_seed", "mean", "std"} and len(entry["per_seed"]) == 1
        for m in (*entry["per_seed"], entry["mean"], entry["std"]):
            _assert_m(m)
        assert entry["mean"] == entry["per_seed"][0]
        assert all(v == 0.0 for per in entry["std"].values() for p in per.values() for v in p.values())
        # per_seed is exactly what `vlga test` wrote for that run
        (report_path,) = (workdir / f"abl/seed_0/{row}").rglob("planning_metrics.json")
        report = json.loads(report_path.read_text())
        assert entry["per_seed"][0] == {s: report[s] for s in SETTINGS}
        assert on_disk["constant_velocity"] == report["constant_velocity"]
        # 2 val samples, both of the first val scene: one kind
        (kind,) = on_disk["per_kind"][row]
        _assert_m(on_disk["per_kind"][row][kind])
        assert _flat(on_disk["per_kind"][row][kind]) == pytest.approx(_flat(entry["mean"]))
        ci = on_disk["bootstrap_95"][row]["without ego status"]["stp3"]["L2_avg"]
        assert ci[0] <= entry["mean"]["without ego status"]["stp3"]["L2_avg"] <= ci[1]
    _assert_m(on_disk["constant_velocity"])
    _assert_m(on_disk["standing_still"])
    assert on_disk["samples"] == 2 and on_disk["wall_s"] > 0 and "CPUs" in on_disk["machine"]
    # rows differ: no_geometry has no G, the others do
    assert on_disk["rows"]["no_geometry"]["mean"] != on_disk["rows"]["full_vlga"]["mean"]

    table = (workdir / "abl/ablation.md").read_text()
    for label in (*ROWS, "constant velocity", "standing still"):
        assert f"| {label} |" in table
    assert "Per scenario kind" in table
    image = cv2.imread(str(workdir / "abl/ablation.png"))
    assert image is not None and image.shape[0] > 300 and image.shape[1] > 800 and image.std() > 10

    # a third invocation, through the command line, trains nothing and writes the same JSON
    before = (workdir / "abl/ablation.json").read_bytes()
    ckpts = {p: p.stat().st_mtime_ns for p in (workdir / "abl").rglob("*.ckpt")}
    assert main(["ablate", "--seeds", "1", "--out", "abl", "--resamples", "200", "--", *QUICK]) == 0
    out = capsys.readouterr().out
    assert out.count("done, reused") == 5 and "training" not in out
    assert (workdir / "abl/ablation.json").read_bytes() == before
    assert {p: p.stat().st_mtime_ns for p in (workdir / "abl").rglob("*.ckpt")} == ckpts

    # the same directory with another config is refused before anything runs
    code = main(["ablate", "--seeds", "1", "--out", "abl", "--config", "joint:configs/from_baseline.yaml", "--", *QUICK])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "abl: holds an ablation of a different config" in err[0]


@pytest.mark.parametrize("args, message", [
    (["--seeds", "0"], "--seeds must be at least 1"),
    (["--rows", "no_geometry", "pointmap_only"], "unknown row config 'pointmap_only'"),
    (["--config", "decoder:configs/from_baseline.yaml"], "unknown stage 'decoder'"),
])
def test_bad_input_is_one_line(workdir, capsys, args, message):
    assert main(["ablate", "--out", "abl", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert not (workdir / "abl").exists()


def test_out_dir_holding_something_else_is_refused(workdir, capsys):
    (workdir / "mine").mkdir()
    (workdir / "mine/notes.txt").write_text("keep")
    assert main(["ablate", "--out", "mine"]) == 2
    assert "holds no ablation" in capsys.readouterr().err
    assert [p.name for p in (workdir / "mine").iterdir()] == ["notes.txt"]


def test_parallel_jobs_match_one_after_another(workdir, capsys):
    """--jobs 2: the seeds' baselines train side by side in worker processes, each run's output lands in its
    log file, and the results equal a one-after-another ablation at the workers' thread count."""
    import torch

    from vlga.cli import launch_stage

    quick = [*QUICK, "--trainer.limit_test_batches", "1"]
    parallel = AblationConfig(out=workdir / "par", seeds=2, rows=["no_geometry"], lightning_args=quick,
                              resamples=50, jobs=2)
    lines: list[str] = []
    document = run_ablation(parallel, launch_stage, lines.append)
    events = [line.split(": ", 1) for line in lines if line.startswith(str(workdir / "par/seed_"))]
    first_done = next(i for i, (_, what) in enumerate(events) if what.startswith("done"))
    assert {run for run, what in events[:first_done] if what.startswith("started")} == \
        {str(workdir / f"par/seed_{s}/baseline") for s in (0, 1)}
    for seed in (0, 1):
        for run in ("baseline", "no_geometry"):
            log = (workdir / f"par/seed_{seed}/{run}/ablation_log.txt").read_text()
            assert f"par/seed_{seed}/{run}: training" in log and "Trainer" in log
    assert "Trainer" not in capsys.readouterr().out

    threads = torch.get_num_threads()
    torch.set_num_threads(max(1, (__import__("os").cpu_count() or 1) // 2))
    try:
        sequential = run_ablation(AblationConfig(out=workdir / "seq", seeds=2, rows=["no_geometry"],
                                                 lightning_args=quick, resamples=50), launch_stage)
    finally:
        torch.set_num_threads(threads)
    assert document["rows"] == sequential["rows"]
    again: list[str] = []
    assert run_ablation(parallel, launch_stage, again.append)["rows"] == document["rows"]
    assert sum("done, reused" in line for line in again) == 4 and not any("started" in line for line in again)
    assert document["rows"]["no_geometry"]["per_seed"][0] != document["rows"]["no_geometry"]["per_seed"][1]
