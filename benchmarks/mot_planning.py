"""Cached planning vs full recompute, and stage-aware geometry steps vs naive all-streams autograd.

Usage: python benchmarks/mot_planning.py [--config configs/model/small.yaml] [--batch-size 2] [--repeats 3]
Both contenders of each pair run in this process on the same inputs and weights.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch

from vlga.policy import VLGAPolicy, load_policy_config

ROOT = Path(__file__).resolve().parents[1]


def demo_batch(batch_size: int, policy: VLGAPolicy) -> dict:
    """One training batch of the embedded synthetic dataset, as the trainer would see it."""
    from vlga.data.datamodule import NuScenesDataModule

    dm = NuScenesDataModule(batch_size=batch_size)
    dm.processor = policy.processor()
    dm.prepare_data()
    dm.setup("fit")
    return dm.on_after_batch_transfer(next(iter(dm.train_dataloader())), 0)


def best_of(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs/model/small.yaml"))
    ap.add_argument("--batch-size", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.manual_seed(0)
    policy = VLGAPolicy(load_policy_config(args.config)).eval()
    batch = demo_batch(args.batch_size, policy)
    geometry, planner = "geometry", policy.config.planner
    steps = policy.experts[planner].config.num_sample_steps

    policy.requires_grad_(False)
    cached = best_of(lambda: policy.plan(batch, cached=True), args.repeats)
    full = best_of(lambda: policy.plan(batch, cached=False), args.repeats)

    weights = {f"{geometry}.pointmap": 1.0}

    def stage_aware():
        loss, _ = policy.losses(batch, weights)
        loss.backward()

    def naive():
        # What a loop without stage awareness does: every stream, one joint call, autograd everywhere.
        result = policy.run(batch, set(policy.experts), split_frozen=False)
        g = policy.experts[geometry]
        loss = g.loss(result.outputs[geometry], result.streams[geometry], batch)["pointmap"]
        loss.backward()

    policy.train()
    policy.requires_grad_(False)
    for name, p in policy.experts[geometry].named_parameters():
        p.requires_grad_(not name.startswith(policy.experts[geometry].frozen_parts))
    aware = best_of(stage_aware, args.repeats)
    for name, p in policy.named_parameters():
        p.requires_grad_(".backbone." not in name and ".visual." not in name)
    naive_t = best_of(naive, args.repeats)

    with torch.no_grad():  # P's embed reads U's shared vision levels, so the streams come from one run
        streams = policy.run(batch, set(policy.experts) - {planner}).streams
    tokens = {n: s.tokens.shape[1] for n, s in streams.items()}
    print(f"config {args.config}  batch {args.batch_size}  denoising steps {steps}  tokens {tokens}")
    print(f"{'contender':44s} {'seconds':>9s}")
    print(f"{'planning, full recompute per step':44s} {full:9.4f}")
    print(f"{'planning, cached U/P/G prefix':44s} {cached:9.4f}")
    print(f"{'geometry step, naive all-streams autograd':44s} {naive_t:9.4f}")
    print(f"{'geometry step, stage-aware (no A, no-grad U/P)':44s} {aware:9.4f}")
    print(f"RESULT cached_planning_speedup={full / cached:.2f} geometry_step_speedup={naive_t / aware:.2f} "
          f"denoising_steps={steps}")


if __name__ == "__main__":
    main()
