"""VLGA-Base (Large when it fits) on one CUDA GPU: measured peak memory, step time, MFU, plan() latency, and
FlexAttention (compiled) against SDPA with a dense mask.

Usage: python benchmarks/gpu_paper_scale.py [--model base] [--steps 10] [--warmup 3] [--max-microbatch 8]

Random weights (frozen parts bf16, trainable fp32 with AdamW and an fp32 EMA copy, as the memory model of
benchmarks/paper_scale.py assumes), joint stage, bf16 autocast, the paper's input (6 x 3 x 544 x 960, the
prompt padded to paper_scale's text-token count). Figures: torch.cuda.max_memory_allocated per micro-batch
(1, then doubling until out of memory), median step time over ``--steps`` after ``--warmup``, MFU from the
FLOPs FlopCounterMode counts for one step, plan() cached vs full recompute (median ms), Flex vs SDPA (equal
outputs to bf16 tolerance, step times) and the predicted / measured peak ratio. On a machine without CUDA
it stops with one line.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paper_scale import (  # noqa: E402  (the CPU model this script checks)
    MODELS, PEAK_FLOPS, STAGES, ShardingPlan, Step, measure, pad_text, state_bytes,
)
from torch._subclasses.fake_tensor import FakeTensorMode  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from vlga.data.random_batch import random_batch  # noqa: E402
from vlga.policy import VLGAPolicy, load_policy_config, without_weights  # noqa: E402

JOINT = STAGES["joint"]
IMAGE_HW = (544, 960)
TEXT_TOKENS = 680


def build(model: str, backend: str, device: torch.device) -> VLGAPolicy:
    config = without_weights(load_policy_config(MODELS[model]))
    config = dataclasses.replace(config, mot=dataclasses.replace(config.mot, attention_backend=backend))
    torch.manual_seed(0)
    with device:
        policy = VLGAPolicy(config)
    JOINT.apply(policy)
    for p in policy.parameters():
        if not p.requires_grad:
            p.data = p.data.to(torch.bfloat16)
    return policy


def make_batch(policy: VLGAPolicy, micro_batch: int, device: torch.device) -> dict:
    batch = pad_text(policy.processor()(random_batch(micro_batch, IMAGE_HW)), TEXT_TOKENS)
    batch["action_noise"] = torch.randn(micro_batch, 6, 2, generator=torch.Generator().manual_seed(1))
    return {k: v.to(device) if torch.is_tensor(v) else v for k, v in batch.items()}


class Trainer:
    """One joint-stage step: bf16 autocast forward, backward, AdamW, EMA update."""

    def __init__(self, policy: VLGAPolicy):
        self.policy = policy
        self.params = [p for p in policy.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(self.params, lr=5e-5, weight_decay=1e-7)
        self.ema = [p.detach().clone() for p in self.params]

    def forward(self, batch: dict) -> torch.Tensor:
        with torch.autocast("cuda", dtype=torch.bfloat16):
            return self.policy.losses(batch, JOINT.active)[0]

    def step(self, batch: dict) -> float:
        loss = self.forward(batch)
        loss.backward()
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        with torch.no_grad():
            torch._foreach_lerp_(self.ema, self.params, 2e-4)
        return float(loss)


def median_ms(fn, steps: int, warmup: int) -> float:
    for _ in range(warmup):
        fn()
    torch.cuda.synchronize()
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        fn()
        torch.cuda.synchronize()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def counted_flops(policy: VLGAPolicy, batch: dict) -> int:
    with FlopCounterMode(display=False) as counter:
        with torch.autocast("cuda", dtype=torch.bfloat16):
            loss = Step(policy)(lambda: policy.losses(batch, JOINT.active)[0])
        loss.backward()
    policy.zero_grad(set_to_none=True)
    return counter.get_total_flops()


def predicted_peak_gb(model: str, micro_batch: int) -> float:
    """paper_scale's memory model for one GPU (no DDP buckets: a single process)."""
    mode = FakeTensorMode()
    config = without_weights(load_policy_config(MODELS[model]))
    config = dataclasses.replace(config, mot=dataclasses.replace(config.mot, attention_backend="sdpa"))
    with mode:
        policy = VLGAPolicy(config)
        JOINT.apply(policy)
    batch = pad_text(policy.processor()(random_batch(1, IMAGE_HW)), TEXT_TOKENS)
    batch = {k: mode.from_tensor(v) if torch.is_tensor(v) else v for k, v in batch.items()}
    with mode:
        m = measure(policy, lambda: policy.losses(batch, JOINT.active)[0])
    params = {"all": [sum(p.numel() for p in policy.parameters() if p.requires_grad),
                      sum(p.numel() for p in policy.parameters() if not p.requires_grad)]}
    fixed = sum(state_bytes(params, ShardingPlan("1 GPU", 1, shard=True)).values())
    return (fixed + micro_batch * m.activation_bytes) / 1e9


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="base", choices=["base", "large"])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--max-microbatch", type=int, default=8)
    args = ap.parse_args()
    if not torch.cuda.is_available():
        print("error: gpu_paper_scale needs a CUDA GPU and none is visible; on CPU run "
              "benchmarks/paper_scale.py", file=sys.stderr)
        return 2
    device = torch.device("cuda")
    card = torch.cuda.get_device_name(device)
    print(f"card {card}, torch {torch.__version__}, VLGA-{args.model.capitalize()}, joint stage, "
          "bf16 autocast")
    rows, fields = [], {}
    policy = build(args.model, "flex", device)
    trainer = Trainer(policy)
    flops_one = counted_flops(policy, make_batch(policy, 1, device))
    micro_batch, largest = 1, 0
    while micro_batch <= args.max_microbatch:
        batch = make_batch(policy, micro_batch, device)
        torch.cuda.reset_peak_memory_stats()
        try:
            ms = median_ms(lambda b=batch: trainer.step(b), args.steps, args.warmup)
        except torch.cuda.OutOfMemoryError:
            print(f"micro-batch {micro_batch}: out of memory")
            break
        peak = torch.cuda.max_memory_allocated() / 1e9
        mfu = flops_one * micro_batch / (ms / 1e3) / PEAK_FLOPS
        rows.append((micro_batch, peak, ms, mfu))
        largest = micro_batch
        micro_batch *= 2
        del batch
        torch.cuda.empty_cache()
    print(f"{'micro-batch':>12s}{'peak GB':>10s}{'step ms':>10s}{'MFU':>8s}")
    for mb, peak, ms, mfu in rows:
        print(f"{mb:>12d}{peak:>10.1f}{ms:>10.0f}{mfu:>8.1%}")
    if not rows:
        print("error: micro-batch 1 does not fit this card", file=sys.stderr)
        return 1
    fields.update(gpu_peak_gb_mb1=rows[0][1], gpu_step_ms_mb1=rows[0][2], gpu_mfu_mb1=rows[0][3],
                  gpu_max_microbatch=largest)

    batch = make_batch(policy, 1, device)
    policy.eval()
    cached = median_ms(lambda: policy.plan(batch, cached=True), args.steps, args.warmup)
    full = median_ms(lambda: policy.plan(batch, cached=False), args.steps, args.warmup)
    print(f"plan() cached {cached:.1f} ms, full recompute {full:.1f} ms (median of {args.steps})")
    fields.update(plan_cached_ms=cached, plan_full_ms=full)

    policy.train()
    flex_ms = median_ms(lambda: trainer.step(batch), args.steps, args.warmup)
    del trainer, policy
    torch.cuda.empty_cache()
    sdpa = build(args.model, "sdpa", device)
    sdpa_trainer = Trainer(sdpa)
    sdpa_ms = median_ms(lambda: sdpa_trainer.step(batch), args.steps, args.warmup)
    del sdpa_trainer, sdpa
    torch.cuda.empty_cache()
    # Outputs compared on untrained policies built from one seed: the same weights, two attention backends.
    with torch.no_grad():
        a = build(args.model, "flex", device).eval().plan(batch)["trajectory"].float()
        torch.cuda.empty_cache()
        b = build(args.model, "sdpa", device).eval().plan(batch)["trajectory"].float()
    diff = (a - b).abs().max().item()
    print(f"flex vs sdpa: step {flex_ms:.0f} vs {sdpa_ms:.0f} ms; plan() max |diff| {diff:.3g} m "
          f"({'equal' if torch.allclose(a, b, rtol=2e-2, atol=2e-2) else 'DIFFER'} at bf16 tolerance)")
    fields.update(flex_step_ms=flex_ms, sdpa_step_ms=sdpa_ms, flex_sdpa_plan_max_diff_m=diff)

    predicted = predicted_peak_gb(args.model, 1)
    fields["predicted_over_measured_peak"] = predicted / rows[0][1]
    print(f"predicted peak {predicted:.1f} GB vs measured {rows[0][1]:.1f} GB at micro-batch 1")
    print("RESULT card=" + card.replace(" ", "_") + " "
          + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in fields.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
