"""`vlga ablate`: the paper's Tab. 5 rows trained through the real stages for N seeds, each row evaluated by
`vlga test`'s own code, summarised over seeds (mean ± std), over val samples (bootstrap interval), per scenario
kind and against the reference planners on the same split. Resumable: a run whose marker exists is reused.

Per seed ``s`` the runs live in ``OUT/seed_s/<name>/``: ``baseline`` (configs/baseline_stage.yaml, when the
model has no pretrained P and A to start from), ``geometry`` (configs/geometry_stage.yaml, from the baseline,
when a row starts from the geometry stage) and one run per row (configs/joint_stage.yaml + the row's YAML).
Each row's YAML says where it starts (``model.init_from``): a stage's run directory (``runs/geometry_stage``)
becomes that seed's run of the stage; null becomes the seed's baseline run (through configs/from_baseline.yaml),
or stays null without a baseline (P and A come from the model config's weights).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vlga.atomic import atomic_write_bytes
from vlga.config import ConfigError, read_yaml, read_yaml_tree
from vlga.metrics.evaluation import PLANNERS, Evaluation, Results, SampleErrors, bootstrap_interval, mean_and_std, \
    paired_bootstrap
from vlga.metrics.planning import SETTINGS
from vlga.metrics.report import KIND_COLUMNS, MISSING, column_names, markdown_table, per_kind_table, policy_results, \
    table_columns

#: Runs one `vlga` Lightning command in this process: ["fit" | "test", *arguments]. The CLI passes its own, so
#: this module runs the stages exactly as `vlga fit` / `vlga test` do while staying below the CLI's layer.
Launcher = Callable[[list[str]], object]

ROWS = ("no_geometry", "geometry_no_pointmap", "full_vlga")
ROWS_DIR = Path("configs/ablation")
STAGE_FILES = {"baseline": Path("configs/baseline_stage.yaml"), "geometry": Path("configs/geometry_stage.yaml"),
               "joint": Path("configs/joint_stage.yaml")}
FROM_BASELINE = Path("configs/from_baseline.yaml")
CONFIG_FILE, STARTED, MARKER = "ablation_config.json", "ablation_started.json", "ablation_done.json"
#: The row every other row is compared with, sample by sample and seed by seed.
REFERENCE_ROW = "no_geometry"
#: The plot's quantities: Tab. 5's columns (ST-P3, without ego status).
PLOT_SETTING, PLOT_PROTOCOL = "without ego status", "stp3"


@dataclass
class AblationConfig:
    """out: where every run and summary goes; seeds: runs per row (seeds 0..N-1); rows: names under
    configs/ablation/ or YAML paths; overlays: (stage or None for every stage, YAML path) appended to each
    stage's configs; lightning_args: flags given to every fit and test; baseline: train P and A first (the
    embedded demo has no UniDriveVLA weights); resamples: bootstrap resamplings of the val samples; jobs: runs
    trained at once, each in its own process (see :func:`run_parallel`)."""

    out: Path
    seeds: int = 3
    rows: list[str] = field(default_factory=lambda: list(ROWS))
    overlays: list[tuple[str | None, Path]] = field(default_factory=list)
    lightning_args: list[str] = field(default_factory=list)
    baseline: bool = True
    resamples: int = 2000
    jobs: int = 1


@dataclass
class Run:
    """One training run: its name within the seed, the stage configs it is built from, extra arguments, and
    the run of the same seed it starts from (None: from the model config's weights)."""

    name: str
    configs: list[Path]
    args: list[str]
    evaluate: bool
    after: str | None = None

    def fingerprint(self, out: Path) -> dict:
        """What makes two runs the same: their arguments (``out`` written as ``<out>``, so a moved or
        differently-spelled OUT still matches) and the bytes of every YAML file they read."""
        files = {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for c in self.configs for p in read_yaml_tree(c)}
        return {"configs": [str(c) for c in self.configs], "args": [a.replace(str(out), "<out>") for a in self.args],
                "files": files}


def row_file(row: str) -> Path:
    """A row's YAML: a name under configs/ablation/ or a path; raises naming it when it does not exist."""
    path = Path(row) if row.endswith((".yaml", ".yml")) else ROWS_DIR / f"{row}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in ROWS_DIR.glob("*.yaml")) if ROWS_DIR.is_dir() else []
        raise ConfigError(f"--rows: unknown row config '{row}' ({path} does not exist; rows: {', '.join(known)})")
    return path


def row_name(row: str) -> str:
    return Path(row).stem


def _nested(data: Mapping | None, *keys: str, default=None):
    for key in keys:
        if not isinstance(data, Mapping) or key not in data:
            return default
        data = data[key]
    return data


def _stage_run_dirs() -> dict[str, str]:
    """``<logger save_dir>/<name>`` of the stages a row may start from -> stage: what a row's init_from names
    to start there (``runs/geometry_stage``)."""
    out = {}
    for stage in ("baseline", "geometry"):
        path = STAGE_FILES[stage]
        init = _nested(read_yaml(path), "trainer", "logger", "init_args", default={})
        if isinstance(init, Mapping) and init.get("save_dir") and init.get("name"):
            out[str(Path(init["save_dir"]) / init["name"])] = stage
    return out


def check_config(cfg: AblationConfig) -> None:
    """Refuse bad input before anything trains: seeds < 1, unknown rows or stages, missing YAML files."""
    if cfg.seeds < 1:
        raise ConfigError(f"--seeds must be at least 1, got {cfg.seeds}")
    if cfg.jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {cfg.jobs}")
    if cfg.resamples < 1:
        raise ConfigError(f"--resamples must be at least 1, got {cfg.resamples}")
    if not cfg.rows:
        raise ConfigError("--rows: give at least one row")
    names = [row_name(r) for r in cfg.rows]
    if len(set(names)) != len(names) or set(names) & {"baseline", "geometry"}:
        raise ConfigError(f"--rows: row names must be distinct and not 'baseline' or 'geometry', got {names}")
    for row in cfg.rows:
        read_yaml_tree(row_file(row))
    for stage, path in cfg.overlays:
        if stage is not None and stage not in STAGE_FILES:
            raise ConfigError(f"--config {stage}:{path}: unknown stage '{stage}' (stages: {', '.join(STAGE_FILES)})")
        read_yaml_tree(path)
    for path in [*STAGE_FILES.values(), FROM_BASELINE]:
        read_yaml_tree(path)


def plan_seed(cfg: AblationConfig, seed: int) -> list[Run]:
    """The runs of one seed in training order, each with the arguments that place and seed it."""
    seed_dir = cfg.out / f"seed_{seed}"
    stage_dirs = _stage_run_dirs()
    joint_init = _nested(read_yaml(STAGE_FILES["joint"]), "model", "init_from")

    def overlays(stage: str) -> list[Path]:
        return [path for s, path in cfg.overlays if s in (None, stage)]

    def placed(name: str) -> list[str]:
        # A seed is a draw of the whole training run: the initialisation and the data order.
        return ["--seed_everything", str(seed), "--data.shuffle_seed", str(seed),
                "--trainer.logger.init_args.save_dir", str(seed_dir), "--trainer.logger.init_args.name", name]

    rows = []
    needs: set[str] = set()
    for row in cfg.rows:
        path = row_file(row)
        model = _nested(read_yaml(path), "model", default={})
        init = model["init_from"] if isinstance(model, Mapping) and "init_from" in model else joint_init
        start = stage_dirs.get(str(Path(init))) if init else ("baseline" if cfg.baseline else None)
        if start == "baseline" and not cfg.baseline:
            raise ConfigError(f"{path}: model.init_from names the baseline stage's run, but --no-baseline skips it")
        # The row's YAML last: what makes the row (its losses, dropped experts, start) wins over size and
        # schedule overlays such as configs/nuscenes/joint_base.yaml, which name a start of their own.
        configs = [STAGE_FILES["joint"], *overlays("joint"), *([FROM_BASELINE] if start == "baseline" else []), path]
        args = placed(row_name(row)) + (["--model.init_from", str(seed_dir / start)] if start else [])
        rows.append(Run(row_name(row), configs, args + cfg.lightning_args, evaluate=True, after=start))
        needs |= {start} if start else set()
    runs = []
    if cfg.baseline and needs:
        runs.append(Run("baseline", [STAGE_FILES["baseline"], *overlays("baseline")],
                        placed("baseline") + cfg.lightning_args, evaluate=False))
    if "geometry" in needs:
        start = [FROM_BASELINE] if cfg.baseline else []
        init = ["--model.init_from", str(seed_dir / "baseline")] if cfg.baseline else []
        runs.append(Run("geometry", [STAGE_FILES["geometry"], *start, *overlays("geometry")],
                        placed("geometry") + init + cfg.lightning_args, evaluate=False,
                        after="baseline" if cfg.baseline else None))
    return runs + rows


def machine() -> str:
    """The machine a run used, in words: CPU model and count, the accelerator, torch's version."""
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.partition(":")[2].strip()
                break
    except OSError:
        pass
    device = torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
    return f"{cpu}, {os.cpu_count()} CPUs, {device}, torch {torch.__version__}"


def _config_args(run: Run) -> list[str]:
    return [a for c in run.configs for a in ("--config", str(c))]


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None


def _write_json(path: Path, data) -> None:
    atomic_write_bytes(path, (json.dumps(data, indent=2) + "\n").encode())


def execute(run: Run, seed_dir: Path, launch: Launcher, log: Callable[[str], None]) -> dict:
    """Train (and evaluate) one run unless its marker says it is done -> the marker. A run stopped before its
    marker continues from its own last.ckpt (`--ckpt_path last`); nothing of a run is ever deleted."""
    from vlga.checkpoints import latest_checkpoint

    run_dir = seed_dir / run.name
    marker_path = run_dir / MARKER
    fingerprint = run.fingerprint(seed_dir.parent)
    if marker_path.exists():
        marker = _read_json(marker_path)
        if marker.get("fingerprint") != fingerprint:
            raise ConfigError(f"{run_dir}: holds a finished run of a different config; give another --out")
        log(f"{run_dir}: done, reused")
        return marker
    started_path = run_dir / STARTED
    if started_path.exists() and _read_json(started_path) != fingerprint:
        raise ConfigError(f"{run_dir}: holds an unfinished run of a different config; give another --out")
    _write_json(started_path, fingerprint)
    resume = ["--ckpt_path", "last"] if any(run_dir.rglob("last*.ckpt")) else []
    log(f"{run_dir}: {'resuming' if resume else 'training'}")
    started = time.perf_counter()
    launch(["fit", *_config_args(run), *run.args, *resume])
    wall = {"fit": time.perf_counter() - started}
    checkpoint = latest_checkpoint(run_dir)
    if run.evaluate:
        started = time.perf_counter()
        # `vlga test` writes its report next to the checkpoint it evaluates, as for any run.
        launch(["test", *_config_args(run), *run.args, "--ckpt_path", str(checkpoint), "--trainer.logger", "false"])
        wall["test"] = time.perf_counter() - started
    marker = {"fingerprint": fingerprint, "report_dir": os.path.relpath(checkpoint.parent, run_dir),
              "wall_s": wall, "machine": machine()}
    _write_json(marker_path, marker)  # atomically, after the evaluation: its existence means "done"
    return marker


LOG_FILE = "ablation_log.txt"


def _worker_init(slots, threads: int, gpus: Sequence[str]) -> None:
    """A pool worker takes a slot number: its share of the CPU threads and, with GPUs, one of them."""
    slot = slots.get()
    if gpus:
        os.environ["CUDA_VISIBLE_DEVICES"] = gpus[slot % len(gpus)]
    os.environ["OMP_NUM_THREADS"] = str(threads)
    import torch

    torch.set_num_threads(threads)


def _execute_logged(run: Run, seed_dir: Path, launch: Launcher) -> dict:
    """:func:`execute` in a pool worker, its output (progress bars, warnings) appended to the run's log file."""
    run_dir = seed_dir / run.name
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / LOG_FILE, "ab") as sink:
        saved = os.dup(1), os.dup(2)
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            return execute(run, seed_dir, launch, lambda line: print(line, flush=True))
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _visible_gpus() -> list[str]:
    import torch

    if not torch.cuda.is_available():
        return []
    listed = os.environ.get("CUDA_VISIBLE_DEVICES")
    return [g.strip() for g in listed.split(",") if g.strip()] if listed else \
        [str(i) for i in range(torch.cuda.device_count())]


def run_parallel(plans: Mapping[int, Sequence[Run]], out: Path, jobs: int, launch: Launcher,
                 log: Callable[[str], None]) -> dict[int, dict[str, dict]]:
    """Every seed's runs, ``jobs`` at a time, each in a fresh (spawned) process once the run it starts from is
    done -> seed -> run name -> marker. Each process gets cpu_count // jobs threads and, where there are GPUs,
    one of them (round-robin); its output goes to ``<run>/ablation_log.txt``. ``launch`` must be picklable (a
    module-level function). A failed run stops new ones; those running finish, then its error is raised."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    context = multiprocessing.get_context("spawn")
    slots = context.Queue()
    for slot in range(jobs):
        slots.put(slot)
    threads = max(1, (os.cpu_count() or 1) // jobs)
    markers: dict[int, dict[str, dict]] = {seed: {} for seed in plans}
    # Earlier stages first, seeds side by side: the baselines of different seeds run together.
    pending = sorted(((i, seed, run) for seed, runs in plans.items() for i, run in enumerate(runs)),
                     key=lambda item: (item[0], item[1]))
    running: dict = {}
    failure: BaseException | None = None
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_worker_init,
                             initargs=(slots, threads, _visible_gpus())) as pool:
        while pending or running:
            ready = [item for item in pending if failure is None
                     and (item[2].after is None or item[2].after in markers[item[1]])]
            reused = [item for item in ready if (out / f"seed_{item[1]}" / item[2].name / MARKER).exists()]
            for _, seed, run in reused:  # finished earlier: checked and reported here, no worker needed
                markers[seed][run.name] = execute(run, out / f"seed_{seed}", launch, log)
            pending = [item for item in pending if item not in reused]
            if reused:
                continue  # the runs that start from them may be ready now
            for item in ready[:max(0, jobs - len(running))]:
                pending.remove(item)
                _, seed, run = item
                log(f"{out / f'seed_{seed}' / run.name}: started (output in {LOG_FILE})")
                running[pool.submit(_execute_logged, run, out / f"seed_{seed}", launch)] = (seed, run)
            if not running:
                break
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                seed, run = running.pop(future)
                try:
                    markers[seed][run.name] = future.result()
                except BaseException as exc:  # noqa: BLE001 - re-raised once the running runs are finished
                    failure = failure or exc
                    log(f"{out / f'seed_{seed}' / run.name}: failed ({exc})")
                    continue
                wall = " + ".join(f"{k} {v:.0f} s" for k, v in markers[seed][run.name]["wall_s"].items())
                log(f"{out / f'seed_{seed}' / run.name}: done ({wall})")
    if failure is not None:
        raise failure
    return markers


def _claim_out(cfg: AblationConfig) -> None:
    """OUT is new, empty, or an ablation of this config (seeds may grow); anything else is refused."""
    record = {"baseline": cfg.baseline, "overlays": [[s, str(p)] for s, p in cfg.overlays],
              "lightning_args": cfg.lightning_args,
              "stage_files": {str(p): hashlib.sha256(p.read_bytes()).hexdigest()
                              for c in [*STAGE_FILES.values(), FROM_BASELINE] for p in read_yaml_tree(c)}}
    path = cfg.out / CONFIG_FILE
    if path.exists():
        held = _read_json(path)
        if held != record:
            diff = sorted(k for k in record if held.get(k) != record[k])
            raise ConfigError(f"{cfg.out}: holds an ablation of a different config (differs in "
                              f"{', '.join(diff) or 'format'}); give another --out")
        return
    if cfg.out.exists() and (not cfg.out.is_dir() or any(cfg.out.iterdir())):
        raise ConfigError(f"{cfg.out}: exists and holds no ablation ({CONFIG_FILE} missing); give an empty or new --out")
    cfg.out.mkdir(parents=True, exist_ok=True)
    _write_json(path, record)


def run_ablation(cfg: AblationConfig, launch: Launcher, log: Callable[[str], None] = print) -> dict:
    """Train and evaluate every (seed, row), then write OUT/ablation.json, .md and .png -> the JSON document."""
    check_config(cfg)
    cfg = dataclasses.replace(cfg, out=Path(os.path.abspath(cfg.out)))
    _claim_out(cfg)
    plans = {seed: plan_seed(cfg, seed) for seed in range(cfg.seeds)}
    if cfg.jobs == 1:
        markers = {seed: {run.name: execute(run, cfg.out / f"seed_{seed}", launch, log) for run in runs}
                   for seed, runs in plans.items()}
    else:
        markers = run_parallel(plans, cfg.out, cfg.jobs, launch, log)
    report_dirs = {row_name(r): [cfg.out / f"seed_{s}" / row_name(r) / markers[s][row_name(r)]["report_dir"]
                                 for s in range(cfg.seeds)] for r in cfg.rows}
    evaluations = {row: [Evaluation.from_json(_read_json(d / "planning_samples.json")) for d in dirs]
                   for row, dirs in report_dirs.items()}
    reports = {row: [policy_results(_read_json(d / "planning_metrics.json")) for d in dirs]
               for row, dirs in report_dirs.items()}
    all_markers = [m for per in markers.values() for m in per.values()]
    document = summarize(reports, evaluations, cfg.resamples)
    document["wall_s"] = round(sum(v for m in all_markers for v in m["wall_s"].values()), 1)
    document["machine"] = "; ".join(sorted({m["machine"] for m in all_markers}))
    _write_json(cfg.out / "ablation.json", document)
    text = ablation_tables(document)
    atomic_write_bytes(cfg.out / "ablation.md", text.encode())
    plot = write_plot(document, cfg.out / "ablation.png")
    log(text)
    log(f"ablation written to {cfg.out / 'ablation.json'}, {cfg.out / 'ablation.md'} and {plot}")
    return document


def summarize(reports: Mapping[str, Sequence[Results]], evaluations: Mapping[str, Sequence[Evaluation]],
              resamples: int) -> dict:
    """The ablation document: per row its seeds' results (as `vlga test` wrote them), mean and std; the reference
    planners on the same samples; per kind; bootstrap intervals of each row's seed mean over the samples; and
    ``paired_vs_no_geometry``: row -> setting -> protocol -> metric -> {"mean_diff", "ci95"}, each other row's
    seed mean minus no_geometry's with a paired bootstrap interval over the samples and seeds (seed s of a row
    against seed s of no_geometry; null without a no_geometry row)."""
    first = next(iter(evaluations.values()))[0]
    tokens = sorted(first.sample_tokens)
    aligned = {row: [e.aligned_to(tokens) for e in evs] for row, evs in evaluations.items()}
    reference = aligned[next(iter(aligned))][0]
    for row, evs in aligned.items():
        for e in evs:
            for planner in PLANNERS[1:]:
                for setting, errors in e.errors[planner].items():
                    ref = reference.errors[planner][setting]
                    if not (np.allclose(errors.l2_m, ref.l2_m) and np.array_equal(errors.collision, ref.collision)):
                        raise ValueError(f"row {row}: evaluated on other data than the first row ({planner} differs)")
    document: dict = {"rows": {}, "constant_velocity": reference.results("constant_velocity"),
                      "standing_still": reference.results("standing_still"), "per_kind": {},
                      "per_kind_baselines": {p: reference.per_kind(p) for p in PLANNERS[1:]},
                      "bootstrap_95": {}, "samples": len(tokens), "seeds": len(next(iter(reports.values())))}
    for row, per_seed in reports.items():
        mean, std = mean_and_std(per_seed)
        document["rows"][row] = {"per_seed": list(per_seed), "mean": mean, "std": std}
        seed_mean = Evaluation(tokens, reference.kinds, {"policy": {
            s: SampleErrors.mean([e.errors["policy"][s] for e in aligned[row]]) for s in SETTINGS
            if s in aligned[row][0].errors["policy"]}})
        document["per_kind"][row] = seed_mean.per_kind("policy")
        document["bootstrap_95"][row] = _interval(seed_mean, "policy", resamples)
    for planner in PLANNERS[1:]:
        document["bootstrap_95"][planner] = _interval(reference, planner, resamples)
    document["paired_vs_no_geometry"] = None if REFERENCE_ROW not in aligned else \
        {row: _paired(evs, aligned[REFERENCE_ROW], resamples) for row, evs in aligned.items() if row != REFERENCE_ROW}
    return document


def _paired(rows: Sequence[Evaluation], references: Sequence[Evaluation], resamples: int) -> dict:
    out = {}
    for setting in (s for s in SETTINGS if s in references[0].errors["policy"]):
        diff = paired_bootstrap([e.errors["policy"][setting] for e in rows],
                                [e.errors["policy"][setting] for e in references], resamples)
        out[setting] = {p: {k: {"mean_diff": d, "ci95": list(ci)} for k, (d, ci) in per.items()}
                        for p, per in diff.items()}
    return out


def _interval(evaluation: Evaluation, planner: str, resamples: int) -> dict:
    return {s: {p: {k: list(v) for k, v in per.items()}
                for p, per in bootstrap_interval(e, resamples).items()}
            for s, e in evaluation.errors[planner].items()}


def _cell(mean: float, std: float | None, interval: Sequence[float], scale: float) -> str:
    spread = f" ± {std * scale:.2f}" if std is not None else ""
    return f"{mean * scale:.2f}{spread} [{interval[0] * scale:.2f}, {interval[1] * scale:.2f}]"


def _difference(entry: Mapping, scale: float) -> str:
    low, high = entry["ci95"]
    return f"{entry['mean_diff'] * scale:+.2f} [{low * scale:+.2f}, {high * scale:+.2f}]"


def _entries(document: Mapping):
    """(label, mean results, std results or None, intervals) of each row, then of each reference planner."""
    for row, entry in document["rows"].items():
        yield row, entry["mean"], entry["std"], document["bootstrap_95"][row]
    for planner in PLANNERS[1:]:
        yield planner.replace("_", " "), document[planner], None, document["bootstrap_95"][planner]


def ablation_tables(document: Mapping) -> str:
    """Markdown: the Tab. 5 summary (averages), the full 16 columns, and the per-kind averages."""
    seeds, samples = document["seeds"], document["samples"]
    note = (f"mean ± std over {seeds} seed(s) [bootstrap 95 % interval of the seed mean over {samples} val "
            f"samples]; L2 in m, collision in %; reference planners have no seeds")
    summary_header = ["Row", *(f"{label}, {s}" for s in SETTINGS for _, _, label, _ in KIND_COLUMNS)]
    summary, full = [], []
    for label, mean, std, ci in _entries(document):
        summary.append([label, *(_cell(mean[s][p][k], std[s][p][k] if std else None, ci[s][p][k], scale)
                                 if s in mean else MISSING for s in SETTINGS for p, k, _, scale in KIND_COLUMNS)])
        for s in (s for s in SETTINGS if s in mean):
            full.append([label, s, *(_cell(mean[s][p][k], std[s][p][k] if std else None, ci[s][p][k], scale)
                                     for p, k, _, scale in table_columns())])
    parts = [f"## Ablation ({note})\n", markdown_table(summary_header, summary), "\n### All columns\n",
             markdown_table(["Row", "Setting", *column_names()], full)]
    paired = document.get("paired_vs_no_geometry")
    if paired:
        rows = [[row, *(_difference(per[s][p][k], scale) if s in per else MISSING
                        for s in SETTINGS for p, k, _, scale in KIND_COLUMNS)] for row, per in paired.items()]
        parts += [f"\n### Paired difference to {REFERENCE_ROW} (row - {REFERENCE_ROW} [paired bootstrap 95 % interval "
                  f"over the {samples} val samples and the {seeds} seed(s), seed s against seed s])\n",
                  markdown_table(summary_header, rows)]
    kinds = {row: per for row, per in document["per_kind"].items() if per}
    kinds.update({p: per for p, per in document["per_kind_baselines"].items() if per})
    if kinds:
        parts += ["\n### Per scenario kind (seed means)\n", per_kind_table(kinds)]
    return "".join(parts)


def write_plot(document: Mapping, path: Path) -> Path:
    """Bars per row (seed dots) and the reference planners: L2 avg and collision avg side by side (Tab. 5's
    ST-P3, without ego status; with ego status where that is all there is)."""
    from vlga.viz.bars import Panel, render_bars
    from vlga.viz.image_io import save_png

    setting = PLOT_SETTING if PLOT_SETTING in next(iter(document["rows"].values()))["mean"] else SETTINGS[0]
    panels = []
    for key, title, y_label, scale in (("L2_avg", "L2 avg", "L2 (m)", 1.0), ("col_avg", "Collision avg", "Col (%)", 100.0)):
        values = {row: [m[setting][PLOT_PROTOCOL][key] * scale for m in entry["per_seed"]]
                  for row, entry in document["rows"].items()}
        refs = {p: [document[p][setting][PLOT_PROTOCOL][key] * scale] for p in PLANNERS[1:]}
        panels.append(Panel(f"{title} (ST-P3, {setting})", y_label, {**values, **refs}, frozenset(refs)))
    caption = f"{document['seeds']} seed(s) per row (dots), {document['samples']} val samples; grey: reference planners"
    return save_png(path, render_bars(panels, caption))
