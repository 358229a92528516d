"""Embedded synthetic nuScenes-format dataset: world, sensors, rendering, writer, cache and `vlga synth`."""

from __future__ import annotations

import time
from collections.abc import Sequence

from vlga.cli_args import ArgumentParser
from vlga.data.errors import DataError
from vlga.data.synth.cache import DEMO_VERSION, demo_root
from vlga.data.synth.world import ALL_KINDS, KINDS
from vlga.data.synth.writer import SynthConfig, generate

__all__ = ["DEMO_VERSION", "SynthConfig", "demo_root", "generate", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``vlga synth --out DIR [--scenes N] [--seed S] [--keyframes K] [--kinds KIND ...]
    [--obstacle-scale LOW HIGH] [--random-layout]``."""
    parser = ArgumentParser(prog="vlga synth", description="Write a synthetic nuScenes-format dataset.")
    parser.add_argument("--out", required=True)
    parser.add_argument("--scenes", type=int, default=SynthConfig.num_scenes,
                        help=f"scenes (default {SynthConfig.num_scenes}, the demo set's; the last quarter is val, "
                             f"the demo set's {SynthConfig.val_scenes})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keyframes", type=int, default=20)
    parser.add_argument("--kinds", nargs="+", choices=ALL_KINDS, default=list(KINDS),
                        help="scenario kinds the scenes cycle through (default: the five of the demo set)")
    parser.add_argument("--obstacle-scale", nargs=2, type=float, metavar=("LOW", "HIGH"),
                        help="scale the stop / nudge / stop_or_go obstacle car by a factor drawn from [LOW, HIGH]")
    parser.add_argument("--random-layout", action="store_true",
                        help="random obstacle distance, stop gap, truck size and kerb cars' size and offset")
    args = parser.parse_args(argv)
    if args.scenes < 2 or args.keyframes < 2:
        raise DataError("--scenes and --keyframes must each be at least 2 (one train and one val scene)")
    config = SynthConfig(
        num_scenes=args.scenes,
        keyframes_per_scene=args.keyframes,
        seed=args.seed,
        val_scenes=SynthConfig.val_scenes if args.scenes == SynthConfig.num_scenes else max(1, args.scenes // 4),
        kinds=tuple(args.kinds),
        obstacle_scale=args.obstacle_scale,
        random_layout=args.random_layout,
    )
    start = time.perf_counter()
    generate(args.out, config)
    print(f"wrote {args.scenes} scenes ({DEMO_VERSION}) to {args.out} in {time.perf_counter() - start:.1f} s")
    return 0
