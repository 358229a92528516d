"""`vlga ablate` on the embedded demo, a few steps per stage: the ablation.json layout, the tables with the
reference planners, the plot, a killed ablation resumed with its finished runs reused, and bad input."""

import json

import cv2
import numpy as np
import pytest

from vlga.cli import build_cli, check_configs, main
from vlga.metrics import METRIC_KEYS
from vlga.metrics.evaluation import PLANNERS, Evaluation, SampleErrors
from vlga.training.ablation import ROWS, AblationConfig, ablation_tables, plan_seed, run_ablation, summarize

pytestmark = pytest.mark.long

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
    # the paired difference to no_geometry is the difference of the rows' seed means, its interval around it
    assert set(on_disk["paired_vs_no_geometry"]) == set(ROWS) - {"no_geometry"}
    for row, per in on_disk["paired_vs_no_geometry"].items():
        for s in SETTINGS:
            for protocol, metrics in per[s].items():
                for key, entry in metrics.items():
                    expected = on_disk["rows"][row]["mean"][s][protocol][key] - \
                        on_disk["rows"]["no_geometry"]["mean"][s][protocol][key]
                    assert entry["mean_diff"] == pytest.approx(expected, abs=1e-9)
                    assert entry["ci95"][0] - 1e-9 <= entry["mean_diff"] <= entry["ci95"][1] + 1e-9

    table = (workdir / "abl/ablation.md").read_text()
    for label in (*ROWS, "constant velocity", "standing still"):
        assert f"| {label} |" in table
    assert "Per scenario kind" in table and "### Paired difference to no_geometry" in table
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


def _evaluation(l2_m, kinds=None):
    """An evaluation of len(l2_m) samples whose policy has per-step L2 ``l2_m`` (N, 6) and never collides; the
    reference planners standing still at 1 m."""
    n = len(l2_m)
    errors = {p: {s: SampleErrors(np.ones((n, 6)) if p != "policy" else np.asarray(l2_m), np.zeros((n, 6)))
                  for s in SETTINGS} for p in PLANNERS}
    return Evaluation([f"t{i}" for i in range(n)], kinds or [None] * n, errors)


def test_paired_difference_to_no_geometry_pairs_samples_and_seeds():
    rng = np.random.default_rng(0)
    base = [np.abs(rng.normal(1.0, 0.5, (30, 6))) for _ in range(2)]  # hard and easy samples, per seed
    evaluations = {"no_geometry": [_evaluation(b) for b in base],
                   "full_vlga": [_evaluation(b + 0.1) for b in base],  # 10 cm worse on every sample
                   "same": [_evaluation(b) for b in base]}
    reports = {row: [e.results() for e in evs] for row, evs in evaluations.items()}
    document = summarize(reports, evaluations, resamples=200)
    paired = document["paired_vs_no_geometry"]
    assert set(paired) == {"full_vlga", "same"}
    for s in SETTINGS:
        for protocol in ("stp3", "uniad"):
            for key, entry in paired["full_vlga"][s][protocol].items():
                expected = 0.1 if key.startswith("L2") else 0.0
                assert entry["mean_diff"] == pytest.approx(expected) and entry["ci95"] == pytest.approx([expected] * 2)
            assert all(e == {"mean_diff": 0.0, "ci95": [0.0, 0.0]} for e in paired["same"][s][protocol].values())
    # each row's own interval is wide (the samples differ in difficulty); the paired one is not
    own = document["bootstrap_95"]["full_vlga"]["without ego status"]["uniad"]["L2_avg"]
    assert own[1] - own[0] > 0.05
    table = ablation_tables(document)
    assert "### Paired difference to no_geometry" in table and "| full_vlga | +0.10 [+0.10, +0.10] |" in table
    del evaluations["no_geometry"], reports["no_geometry"]
    assert summarize(reports, evaluations, resamples=10)["paired_vs_no_geometry"] is None


def test_a_seed_draws_the_data_order_too(workdir):
    runs = plan_seed(AblationConfig(out=workdir / "abl", seeds=3), 2)
    for run in runs:
        assert run.args[run.args.index("--seed_everything") + 1] == "2"
        assert run.args[run.args.index("--data.shuffle_seed") + 1] == "2"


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
