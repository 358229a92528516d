"""Cached planning vs full recompute, where a plan's time goes, and stage-aware geometry steps vs naive
all-streams autograd.

Usage: python benchmarks/mot_planning.py [--config configs/model/small.yaml] [--batch-size 2] [--repeats 3]
       [--threads N] [--no-compile]
The contenders of each comparison run in this process on the same inputs, noise and weights (random: no
checkpoint is loaded). The planning contenders take turns in every round, so load on a shared machine hits
them alike; per part the median over rounds is printed. "per-step (today's)" is the sampling step without the
planner's split embed (each step re-embeds and rebuilds the mask over every prefix key: the fallback path);
"split" builds mask, positions and conditioning once per plan; "compiled" is ``plan(compile=True)``: the split
step and the prefix's static parts and MoT layers through torch.compile (inductor; --no-compile skips it, its
first plan is the compile and is not timed).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from vlga.closed_loop.pid import TrajectoryController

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


def split_of_plans(policy: VLGAPolicy, batch: dict, repeats: int, compile: bool) -> dict[str, dict[str, float]]:
    """Per contender, the median ms of each part of one plan: encode, mask, steps, controller, total."""
    planner = policy.experts[policy.config.planner]
    controller = TrajectoryController()

    def fallback(*_):  # the planner seen without its split: today's per-step re-embed
        return None

    def run(name: str) -> dict[str, float]:
        times: dict[str, float] = {}
        t0 = time.perf_counter()
        if name == "today's step":
            planner.condition = fallback
        try:
            traj = policy.plan(batch, cached=name != "full recompute", compile=name == "compiled step",
                               times=times)["trajectory"]
        finally:
            planner.__dict__.pop("condition", None)
        t1 = time.perf_counter()
        controller.step(traj[0].float().cpu().numpy(), 4.0, np.array([0.0, 20.0]))
        times["controller"] = time.perf_counter() - t1
        times["total"] = time.perf_counter() - t0
        return {k: 1e3 * v for k, v in times.items()}

    names = ["full recompute", "today's step", "split step"] + (["compiled step"] if compile else [])
    if compile:
        policy.compile_planning()
    rounds: dict[str, list[dict[str, float]]] = {n: [] for n in names}
    for r in range(repeats + 1):
        for n in names:
            out = run(n)
            if r:  # round 0 warms up (and compiles)
                rounds[n].append(out)
    return {n: {k: statistics.median(o[k] for o in rounds[n]) for k in rounds[n][0]} for n in names}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs/model/small.yaml"))
    ap.add_argument("--batch-size", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--no-compile", action="store_true", help="skip the compiled plan (its compile takes minutes)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    policy = VLGAPolicy(load_policy_config(args.config)).eval()
    batch = demo_batch(args.batch_size, policy)
    geometry, planner = "geometry", policy.config.planner
    steps = policy.experts[planner].config.num_sample_steps

    policy.requires_grad_(False)
    batch["action_noise"] = torch.randn(args.batch_size, 6, 2, generator=torch.Generator().manual_seed(1))
    split = split_of_plans(policy, batch, args.repeats, not args.no_compile)
    del batch["action_noise"]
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

    with torch.no_grad():  # each expert embeds on what the experts before it shared
        encoded = policy.run(batch, set(policy.experts) - {planner}).streams
    tokens = {n: s.tokens.shape[1] for n, s in encoded.items()}
    print(f"config {args.config}  batch {args.batch_size}  denoising steps {steps}  tokens {tokens}  "
          f"threads {torch.get_num_threads()}")
    print(f"{'contender':44s} {'seconds':>9s}")
    print(f"{'planning, full recompute per step':44s} {full:9.4f}")
    print(f"{'planning, cached U/P/G prefix':44s} {cached:9.4f}")
    print(f"{'geometry step, naive all-streams autograd':44s} {naive_t:9.4f}")
    print(f"{'geometry step, stage-aware (no A, no-grad U/P)':44s} {aware:9.4f}")
    print(f"\nper plan, ms (median of {args.repeats} rounds; per-step = steps / {steps})")
    print(f"{'contender':16s} {'total':>8s} {'encode':>8s} {'mask':>8s} {'per-step':>9s} {'controller':>11s}")
    for name, ms in split.items():
        print(f"{name:16s} {ms['total']:8.2f} {ms['encode']:8.2f} {ms.get('mask', 0.0):8.2f} "
              f"{ms['steps'] / steps:9.3f} {ms['controller']:11.3f}")
    today = split["today's step"]["steps"]
    best = split.get("compiled step", split["split step"])
    compiled = (f" step_speedup_compiled={today / split['compiled step']['steps']:.2f}"
                f" split_planning_speedup_compiled={split['full recompute']['total'] / best['total']:.2f}"
                if "compiled step" in split else "")
    print(f"RESULT cached_planning_speedup={full / cached:.2f} geometry_step_speedup={naive_t / aware:.2f} "
          f"denoising_steps={steps} step_speedup_split={today / split['split step']['steps']:.2f}{compiled} "
          f"split_planning_speedup={split['full recompute']['total'] / split['split step']['total']:.2f}")


if __name__ == "__main__":
    main()
