"""`vlga` command line: Lightning subcommands (fit/validate/test/predict) plus the project's tools."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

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
}
USAGE = f"usage: vlga {{{','.join(LIGHTNING + tuple(TOOLS))}}} ... (vlga COMMAND --help for details)"


def _tool(target: str) -> Callable[[list[str]], int]:
    module, _, fn = target.partition(":")
    return getattr(importlib.import_module(module), fn)


def _user_errors() -> tuple[type[BaseException], ...]:
    """Exceptions that mean bad input, printed as one line with exit status 2: vlga's config, checkpoint and
    data errors are ValueErrors; a config-derived missing key is a KeyError; plug-in registry errors; plus the
    parser's own errors."""
    from jsonargparse import ArgumentError

    from vlga.registry import RegistryError

    return (ValueError, KeyError, RegistryError, FileNotFoundError, ArgumentError)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0 if argv else 2
    command = argv[0]
    try:
        if command in TOOLS:
            return int(_tool(TOOLS[command])(argv[1:]) or 0)
        if command in LIGHTNING:
            build_cli(argv)
            return 0
    except _user_errors() as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    print(f"error: unknown command '{command}'. {USAGE}", file=sys.stderr)
    return 2


# --- Lightning -----------------------------------------------------------------------------------------
def run_dir(trainer) -> Path:
    """Where this config's runs live (``<logger save_dir>/<name>``); its newest last.ckpt is "the run's"."""
    logger = trainer.logger
    return Path(logger.save_dir) / logger.name if logger is not None else Path(trainer.default_root_dir)


def default_data_module(parser) -> None:
    """A ``data:`` block without ``class_path`` is the nuScenes-format module (nuScenes or the demo set)."""
    parser.set_defaults({"data": {"class_path": "vlga.data.datamodule.NuScenesDataModule"}})


def build_cli(args: list[str], run: bool = True):
    from lightning.pytorch.callbacks import ModelCheckpoint
    from lightning.pytorch.cli import LightningCLI

    from vlga.data.sample_datamodule import SampleDataModule
    from vlga.training.module import VLGAModule

    class VLGACLI(LightningCLI):
        def add_arguments_to_parser(self, parser) -> None:
            default_data_module(parser)

        def _find_checkpoint(self) -> None:
            sub = self.config_init[self.subcommand]
            if sub.get("ckpt_path"):
                return
            from vlga.checkpoints import latest_checkpoint

            found = latest_checkpoint(run_dir(self.trainer))
            print(f"using checkpoint {found}")
            sub["ckpt_path"] = str(found)

        def before_test(self) -> None:
            self._find_checkpoint()

        def before_validate(self) -> None:
            self._find_checkpoint()

        def before_predict(self) -> None:
            self._find_checkpoint()

    # Passing the process's own argv explicitly makes LightningCLI warn about a double source.
    args_or_none = None if args == sys.argv[1:] else args
    # Every run keeps last.ckpt (what test, resume and export find), besides any callbacks its YAML lists; the
    # module adds its EMA itself (configure_callbacks).
    shared = {"callbacks": [ModelCheckpoint(save_last=True, filename="{epoch}-{step}")]}
    # Subclass mode: a plain `data:` block is the nuScenes/demo module; Bench2Drive names its class_path.
    return VLGACLI(VLGAModule, SampleDataModule, subclass_mode_data=True, args=args_or_none, run=run,
                   seed_everything_default=0, trainer_defaults=shared,
                   save_config_kwargs={"overwrite": True}, parser_kwargs={"exit_on_error": False})


# --- tools ---------------------------------------------------------------------------------------------
def experts_main(argv: list[str]) -> int:
    argparse.ArgumentParser(prog="vlga experts", description="List registered experts and their origin.").parse_args(argv)
    from vlga.experts import available

    return _print_registry(available())


def backbones_main(argv: list[str]) -> int:
    argparse.ArgumentParser(prog="vlga backbones",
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
    p = argparse.ArgumentParser(prog="vlga export",
                                description="Export inference weights (EMA when present, without training-only "
                                            "parts such as the pointmap decoder) to safetensors.")
    p.add_argument("--ckpt", required=True, help="a .ckpt file or a run directory (its newest last.ckpt)")
    p.add_argument("--out", required=True, help="output .safetensors path (never overwritten)")
    args = p.parse_args(argv)
    from vlga.checkpoints import export_safetensors, latest_checkpoint, load_policy

    src = latest_checkpoint(args.ckpt)
    out = export_safetensors(load_policy(src), args.out)
    print(f"exported {src} -> {out}")
    return 0


def visualize_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="vlga visualize",
                                description="Write PNGs: trajectories on the front camera, BEV, cameras + pointmap.")
    p.add_argument("--config", action="append", required=True, help="the run's config(s), as given to vlga fit")
    p.add_argument("--ckpt", default=None, help="checkpoint or run directory (default: the run's latest)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--num", type=int, default=4, help="number of validation samples")
    args = p.parse_args(argv)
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
    out = Path(args.out)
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
