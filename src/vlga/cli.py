"""`vlga` command line: Lightning subcommands (fit/validate/test/predict) plus the project's tools."""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from vlga.cli_args import ArgumentParser

LIGHTNING = ("fit", "validate", "test", "predict")
TOOLS: dict[str, str] = {
    "prepare": "vlga.data.prepare:main",
    "synth": "vlga.data.synth:main",
    "experts": "vlga.cli:experts_main",
    "backbones": "vlga.cli:backbones_main",
    "export": "vlga.cli:export_main",
    "visualize": "vlga.cli:visualize_main",
    "b2d-score": "vlga.closed_loop.b2d_score:main",
    "convert-unidrivevla": "vlga.convert.unidrivevla:main",
    "drive": "vlga.sim.drive:main",
    "ablate": "vlga.cli:ablate_main",
}
#: Short flags of the Lightning subcommands -> the config keys they set (`vlga test --draws 3`).
ALIASES = {"test": {"--draws": "--model.eval_draws"}}
USAGE = f"usage: vlga {{{','.join(LIGHTNING + tuple(TOOLS))}}} ... (vlga COMMAND --help for details)"


def _tool(target: str) -> Callable[[list[str]], int]:
    module, _, fn = target.partition(":")
    return getattr(importlib.import_module(module), fn)


def _user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions that mean bad input, printed as one line with exit status 2: vlga's config, checkpoint,
    data, result and usage errors are ValueErrors; a config-derived missing key is a KeyError; plug-in
    registry errors are LookupErrors; a file that cannot be read or written is an OSError; plus
    jsonargparse's own errors."""
    from jsonargparse import ArgumentError

    return (ValueError, LookupError, OSError, ArgumentError)


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = str(exc).strip() or type(exc).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if lines[0].startswith("Does not validate against any of the Union subtypes") and "Errors:" in lines:
        # jsonargparse's report on a `data:` class whose constructor refused its arguments: the first error
        # listed is the constructor's own one-line message (the others say why `data` is not None).
        errors = lines[lines.index("Errors:") + 1:]
        if errors and errors[0].startswith("- "):
            return errors[0].removeprefix("- ")
    if len(lines) > 1 and lines[0].startswith("Caught ") and "Original Traceback" in text:
        # Re-raised from a DataLoader worker: the message carries the worker's traceback; its last line is
        # "<module>.<ErrorType>: <the message>".
        kind, sep, message = lines[-1].partition(": ")
        return message if sep and kind.endswith(("Error", "Exception")) else lines[-1]
    return " ".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """The one entry point and the one error path: bad input of any command -> ``error: <one line>`` on
    stderr, exit status 2, no traceback."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    command = argv[0]
    if command not in TOOLS and command not in LIGHTNING:
        print(f"error: unknown command '{command}'. {USAGE}", file=sys.stderr)
        return 2
    try:
        if command in TOOLS:
            return int(_tool(TOOLS[command])(argv[1:]) or 0)
        aliases = ALIASES.get(command, {})
        argv = [aliases.get(a, a) for a in argv]
        check_configs(argv[1:])
        build_cli(argv)
        return 0
    except SystemExit as exc:  # --help, or a parser that exits by itself
        return exc.code if isinstance(exc.code, int) else 0 if exc.code is None else 2
    except _user_errors() as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2


# --- Lightning -----------------------------------------------------------------------------------------
def check_configs(args: Sequence[str]) -> None:
    """Read every ``--config`` file and the YAML files it names first, so a syntax error is one line naming
    its file and line (the Lightning parser reports it without the file)."""
    from vlga.config import read_yaml_tree

    for i, arg in enumerate(args):
        path = args[i + 1] if arg == "--config" and i + 1 < len(args) else \
            arg.partition("=")[2] if arg.startswith("--config=") else None
        if path:
            read_yaml_tree(path)


def run_dir(trainer) -> Path:
    """Where this config's runs live (``<logger save_dir>/<name>``); its newest last.ckpt is "the run's"."""
    logger = trainer.logger
    return Path(logger.save_dir) / logger.name if logger is not None else Path(trainer.default_root_dir)


def add_arguments(parser) -> None:
    """vlga's additions to the Lightning parser: a ``data:`` block without ``class_path`` is the
    nuScenes-format module (nuScenes or the demo set); ``checkpoint:`` configures the run's last.ckpt
    (:class:`vlga.training.checkpointing.RunCheckpoint`), which every run keeps (test, resume and export find it)."""
    from vlga.training.checkpointing import RunCheckpoint

    parser.set_defaults({"data": {"class_path": "vlga.data.datamodule.NuScenesDataModule"}})
    parser.add_lightning_class_args(RunCheckpoint, "checkpoint")


def build_cli(args: list[str], run: bool = True):
    from lightning.pytorch.cli import LightningCLI

    from vlga import weights
    from vlga.checkpoints import latest_checkpoint
    from vlga.data.sample_datamodule import SampleDataModule
    from vlga.sharded_checkpoint import META, is_sharded_checkpoint
    from vlga.training.checkpointing import AtomicCheckpointIO, RunConfigSave
    from vlga.training.module import VLGAModule
    from vlga.weights import CheckpointError

    class VLGACLI(LightningCLI):
        def add_arguments_to_parser(self, parser) -> None:
            add_arguments(parser)

        def _parse_ckpt_path(self) -> None:
            # Lightning reads --ckpt_path here for its hyper-parameters, with torch.load: read it through
            # vlga.weights first, so a truncated file or a pickle payload is one line, not a traceback.
            sub = self.config.get("subcommand")
            path = self.config[sub].get("ckpt_path") if sub else None
            if path and path != "last":  # a sharded run's checkpoint directory: its non-tensor part
                weights.read_file(Path(path) / META if is_sharded_checkpoint(path) else path)
            # Lightning would lay the checkpoint's model arguments over the command line, silently dropping
            # e.g. --model.report_dir; with a --config, the config and flags are what runs (as for `last`, and a
            # checkpoint of another model is refused when its weights load).
            if sub and not self.config[sub].get("config"):
                super()._parse_ckpt_path()

        def _instantiate_trainer(self, config, callbacks):
            # Every checkpoint the trainer writes or reads: atomic writes, weights-only reads.
            plugins = config.get("plugins") or []
            config["plugins"] = [*(plugins if isinstance(plugins, list) else [plugins]), AtomicCheckpointIO()]
            return super()._instantiate_trainer(config, callbacks)

        def _resolve_checkpoint(self, required: bool) -> None:
            """``--ckpt_path last`` (or none, for evaluation): the newest last.ckpt of this config's runs."""
            sub = self.config_init[self.subcommand]
            given = sub.get("ckpt_path")
            if given and given != "last":
                return
            if given is None and not required:
                return
            try:
                found = latest_checkpoint(run_dir(self.trainer))
            except CheckpointError as exc:
                raise CheckpointError(f"--ckpt_path {given or '(none given)'}: {exc}") from None
            print(f"using checkpoint {found}")
            sub["ckpt_path"] = str(found)

        def before_fit(self) -> None:
            self._resolve_checkpoint(required=False)

        def before_test(self) -> None:
            self._resolve_checkpoint(required=True)

        def before_validate(self) -> None:
            self._resolve_checkpoint(required=True)

        def before_predict(self) -> None:
            self._resolve_checkpoint(required=True)

    # Passing the process's own argv explicitly makes LightningCLI warn about a double source.
    args_or_none = None if args == sys.argv[1:] else args
    # Subclass mode: a plain `data:` block is the nuScenes/demo module; Bench2Drive names its class_path.
    # The module adds its EMA itself (configure_callbacks).
    return VLGACLI(VLGAModule, SampleDataModule, subclass_mode_data=True, args=args_or_none, run=run,
                   seed_everything_default=0, save_config_callback=RunConfigSave,
                   save_config_kwargs={"overwrite": True},
                   parser_kwargs={"exit_on_error": False})


# --- tools ---------------------------------------------------------------------------------------------
def experts_main(argv: list[str]) -> int:
    ArgumentParser(prog="vlga experts", description="List registered experts and their origin.").parse_args(argv)
    from vlga.experts import available

    return _print_registry(available())


def backbones_main(argv: list[str]) -> int:
    ArgumentParser(prog="vlga backbones",
                   description="List registered geometry backbones and their origin.").parse_args(argv)
    from vlga.backbones import available

    return _print_registry(available())


def _print_registry(entries) -> int:
    rows = [(e.name, e.origin, e.target) for e in entries]
    widths = [max(len(r[i]) for r in rows + [("name", "origin", "target")]) for i in range(3)]
    for row in [("name", "origin", "target")] + rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
    return 0


def export_main(argv: list[str]) -> int:
    p = ArgumentParser(prog="vlga export",
                       description="Export inference weights (EMA when present, without training-only "
                                   "parts such as the pointmap decoder) to safetensors.")
    p.add_argument("--ckpt", required=True, help="a .ckpt file or a run directory (its newest last.ckpt)")
    p.add_argument("--out", required=True, help="output .safetensors path (not overwritten without --force)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--quantize", default="none", choices=("none", "int8", "fp8"),
                   help="write the frozen experts' weights quantized (U, P, G's backbone: int8 or FP8 with "
                        "per-channel scales); load them with the same quantize setting")
    args = p.parse_args(argv)
    from vlga.checkpoints import check_export_target, export_safetensors, latest_checkpoint, load_policy

    check_export_target(args.out, args.force)  # before the policy is built, not after
    src = latest_checkpoint(args.ckpt)
    out = export_safetensors(load_policy(src, quantize=args.quantize), args.out, overwrite=args.force)
    print(f"exported {src} -> {out}")
    return 0


def ablate_main(argv: list[str]) -> int:
    from vlga.training.ablation import ROWS, STAGE_FILES, AblationConfig, run_ablation

    lightning = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    p = ArgumentParser(prog="vlga ablate",
                       description="Train the paper's Tab. 5 rows through the real stages for N seeds, evaluate "
                                   "each as `vlga test` does, and write OUT/ablation.json, .md (tables) and .png. "
                                   "Resumable: run it again to continue; finished runs are reused. Flags after "
                                   "`--` go to every fit and test (e.g. -- --trainer.max_steps 5).")
    p.add_argument("--seeds", type=int, default=3, help="seeds per row (0..N-1), default 3")
    p.add_argument("--out", required=True, help="directory of the ablation's runs and results")
    p.add_argument("--rows", nargs="+", default=list(ROWS), help=f"row configs: names under configs/ablation/ "
                   f"or YAML paths (default: {' '.join(ROWS)})")
    p.add_argument("--config", action="append", default=[], metavar="[STAGE:]YAML",
                   help=f"overlay for every stage, or for one ({', '.join(STAGE_FILES)}; joint = the rows), "
                        f"e.g. joint:configs/nuscenes/joint_base.yaml; repeatable")
    p.add_argument("--no-baseline", action="store_true",
                   help="the model config loads pretrained P and A (UniDriveVLA): skip the baseline stage")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamplings of the val samples")
    p.add_argument("--jobs", type=int, default=1,
                   help="runs trained at once, each in its own process with its share of the CPU threads and, "
                        "with GPUs, one GPU each (default 1: one after another, in this process)")
    args = p.parse_args(own)
    overlays = []
    for value in args.config:
        stage, sep, rest = value.partition(":")
        named = sep and "/" not in stage and not Path(value).exists()
        overlays.append((stage, Path(rest)) if named else (None, Path(value)))
    run_ablation(AblationConfig(out=Path(args.out), seeds=args.seeds, rows=args.rows, overlays=overlays,
                                lightning_args=lightning, baseline=not args.no_baseline,
                                resamples=args.resamples, jobs=args.jobs), launch_stage)
    return 0


def launch_stage(command: list[str]) -> None:
    """One `vlga fit` / `vlga test` in this process (module-level: `vlga ablate --jobs` sends it to workers)."""
    check_configs(command[1:])
    build_cli(command)


def visualize_main(argv: list[str]) -> int:
    p = ArgumentParser(prog="vlga visualize",
                       description="Write PNGs: trajectories on the front camera, BEV, cameras + pointmap.")
    p.add_argument("--config", action="append", required=True, help="the run's config(s), as given to vlga fit")
    p.add_argument("--ckpt", default=None, help="checkpoint or run directory (default: the run's latest)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--num", type=int, default=4, help="number of validation samples")
    p.add_argument("--force", action="store_true", help="write into a non-empty --out directory")
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not args.force)):
        raise ValueError(f"{out}: --out " + ("names a file; give a directory" if not out.is_dir() else
                                             "is not empty; choose another, or pass --force to write into it"))
    import torch

    from vlga.checkpoints import load_weights
    from vlga.viz import visualize_sample

    cli = build_cli([a for c in args.config for a in ("--config", c)], run=False)
    policy, dm = cli.model.policy, cli.datamodule
    # The same weights `vlga test` and `vlga export` use: EMA, frozen parts reloaded from their own files.
    load_weights(policy, args.ckpt or run_dir(cli.trainer))
    policy.eval()
    dm.processor = policy.processor()
    dm.setup("validate")
    written = 0
    for batch in dm.val_dataloader():
        if written >= args.num:
            break
        batch = dm.on_after_batch_transfer(batch, 0)
        with torch.no_grad():
            result = policy.plan({**batch, "decode_pointmap": True})
        pointmap = result.get("geometry.pointmap_xyz_m")
        for i in range(min(batch["images"].shape[0], args.num - written)):
            sample = {k: v[i].cpu().numpy() if torch.is_tensor(v) else v[i] for k, v in batch.items()}
            sample["images"] = (sample["images"] * 255).round().astype("uint8")
            pm = pointmap[i].float().cpu().numpy() if pointmap is not None else None
            for path in visualize_sample(sample, result["trajectory"][i].float().cpu().numpy(), pm, out / f"{written:03d}"):
                print(path)
            written += 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
