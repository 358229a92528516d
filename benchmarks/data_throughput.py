"""Data-layer throughput on the synthetic demo set: generation, `prepare`, and loader (prepared vs raw).

Usage: python benchmarks/data_throughput.py [--scenes 8] [--workers 1] [--image-size 96 192] [--num-sweeps 10]
Prints a table and ends with one `RESULT key=value ...` line.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from torch.utils.data import DataLoader

from vlga.data.collate import collate_samples
from vlga.data.dataset import NuScenesDataset
from vlga.data.prepare import prepare
from vlga.data.sample import SampleConfig
from vlga.data.synth import DEMO_VERSION, SynthConfig, generate


def _loader_rate(dataset: NuScenesDataset, batch_size: int, workers: int) -> float:
    loader = DataLoader(dataset, batch_size=batch_size, num_workers=workers, collate_fn=collate_samples)
    start = time.perf_counter()
    count = sum(len(batch["sample_token"]) for batch in loader)
    return count / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--image-size", type=int, nargs=2, default=(96, 192), metavar=("H", "W"))
    parser.add_argument("--num-sweeps", type=int, default=10)
    parser.add_argument("--batch-size", type=int, default=4)
    args = parser.parse_args()
    config = SampleConfig(image_hw=tuple(args.image_size), num_sweeps=args.num_sweeps)
    with tempfile.TemporaryDirectory(prefix="vlga-bench-") as tmp:
        tmp_dir = Path(tmp)
        start = time.perf_counter()
        root = generate(
            tmp_dir / "synth", SynthConfig(num_scenes=args.scenes, val_scenes=max(1, args.scenes // 4))
        )
        synth_s = time.perf_counter() - start
        manifest = prepare(
            root, DEMO_VERSION, tmp_dir / "prepared", workers=args.workers, config=config, progress=False
        )
        n = manifest["counts"]["samples"]
        prepare_rate = n / manifest["seconds"]
        resumed = prepare(
            root, DEMO_VERSION, tmp_dir / "prepared", workers=args.workers, config=config, progress=False
        )
        resume_rate = n / resumed["seconds"]
        prepared = NuScenesDataset(None, DEMO_VERSION, "train", config, prepared_dir=tmp_dir / "prepared")
        raw = NuScenesDataset(root, DEMO_VERSION, "train", config, cache_root=tmp_dir / "cache")
        raw_rate = _loader_rate(raw, args.batch_size, 0)  # first pass builds every sample
        cached_rate = _loader_rate(raw, args.batch_size, 0)  # second pass reads the on-the-fly cache
        prepared_rate = _loader_rate(prepared, args.batch_size, 0)
        size_mb = sum(p.stat().st_size for p in (tmp_dir / "prepared").rglob("*.safetensors")) / n / 1e6
    rows = [
        ("synth generate", f"{args.scenes} scenes", f"{synth_s:.1f} s"),
        ("prepare", f"{args.workers} worker(s)", f"{prepare_rate:.1f} samples/s"),
        ("prepare (resume, verified skip)", f"{args.workers} worker(s)", f"{resume_rate:.1f} samples/s"),
        ("loader, raw tables (build)", "0 workers", f"{raw_rate:.1f} samples/s"),
        ("loader, on-the-fly cache", "0 workers", f"{cached_rate:.1f} samples/s"),
        ("loader, prepared safetensors", "0 workers", f"{prepared_rate:.1f} samples/s"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"{'stage':<{width}}  {'setting':<14}  rate")
    for stage, setting, rate in rows:
        print(f"{stage:<{width}}  {setting:<14}  {rate}")
    print(
        f"prepared size: {size_mb:.2f} MB/sample at {args.image_size[0]}x{args.image_size[1]}, "
        f"{args.num_sweeps} sweeps"
    )
    print(
        f"RESULT samples={n} synth_s={synth_s:.2f} prepare_sps={prepare_rate:.2f} "
        f"resume_sps={resume_rate:.2f} loader_raw_sps={raw_rate:.2f} loader_cached_sps={cached_rate:.2f} "
        f"loader_prepared_sps={prepared_rate:.2f} "
        f"prepared_mb_per_sample={size_mb:.3f}"
    )


if __name__ == "__main__":
    main()
