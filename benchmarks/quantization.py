"""Quantized frozen experts (U, P, G's backbone) against float32: planning accuracy on the demo val split and
planning speed, side by side in one process on the same weights, samples and flow-matching noise.

Usage: python benchmarks/quantization.py --ckpt runs/joint_stage [--modes none,int8,int8_dynamic,fp8]
           [--device cpu | cuda] [--repeats 5] [--batches N]
       python benchmarks/quantization.py --model configs/model/small.yaml   # speed only, random weights
The checkpoint is a trained run (`vlga fit --config configs/joint_stage.yaml`; its EMA weights, as `vlga
test` uses). Every mode plans each val batch with the same noise (drawn from a generator seeded by the batch
index) under both ego-status protocols; L2 (m) and collision (%) follow `vlga test`'s UniAD and ST-P3 code.
Speed: the least process CPU time of ``--repeats`` plans of one val batch (the prefix encode, where U / P / G run, and
the whole plan with its 10 sampling steps of A). On a CPU without an FP8 matmul (or a layer whose sizes are
not multiples of 16) FP8 runs as a cast round trip (weight-only emulation); the script says which it used.
Ends with ``RESULT key=value ...``: per mode the L2 ratio and collision difference (points) against float32,
and the speed ratio (float32 time / mode time; > 1 is faster).
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import time

import torch

from vlga.checkpoints import load_policy
from vlga.data.datamodule import NuScenesDataModule
from vlga.metrics.evaluation import EvaluationBuilder
from vlga.conventions.ego_status import PLANNER_SOURCES
from vlga.metrics.planning import PROTOCOLS
from vlga.nn.quantized import MODES, fp8_matmul_available
from vlga.policy import VLGAPolicy, load_policy_config
from vlga.quantization import quantize_frozen


def evaluate(policy: VLGAPolicy, batches: list[dict]) -> dict:
    """{setting: {protocol: {metric: value}}} over ``batches``, with each batch's fixed noise."""
    builder = EvaluationBuilder()
    for batch in batches:
        builder.add_samples(batch["sample_token"], batch.get("scene_description"))
        for source, setting in PLANNER_SOURCES.items():
            builder.add("policy", setting, policy.plan(batch, ego_status_source=source)["trajectory"], batch)
    return builder.build().results("policy")


def best_of(fn, repeats: int, device: torch.device) -> float:
    """The least time of ``repeats`` calls (s). On the CPU the process's CPU time, which other jobs on a
    shared machine do not inflate (with one thread, an unloaded core's wall time); on a GPU wall time."""
    clock = time.perf_counter if device.type == "cuda" else time.process_time
    fn()  # warm-up (and int8_dynamic's one-time packing)
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        times.append(clock() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default="runs/joint_stage", help="a .ckpt or a run directory (its newest last.ckpt)")
    ap.add_argument("--modes", default=None, help="default: none,int8,int8_dynamic,fp8 (CPU), none,int8,fp8 (GPU)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batches", type=int, default=None, help="only the first N val batches (a quick check)")
    ap.add_argument("--model", default=None,
                    help="speed only: a model YAML with random weights (e.g. configs/model/small.yaml) "
                         "instead of --ckpt; accuracy is not measured")
    args = ap.parse_args()
    device = torch.device(args.device)
    modes = (args.modes or ("none,int8,int8_dynamic,fp8" if device.type == "cpu" else "none,int8,fp8")).split(",")
    if modes[0] != "none" or any(m not in MODES for m in modes):
        raise SystemExit(f"--modes: start with none, then any of {', '.join(MODES[1:])}")
    torch.manual_seed(0)
    base = (VLGAPolicy(load_policy_config(args.model)) if args.model else load_policy(args.ckpt)).eval().to(device)
    dm = NuScenesDataModule(batch_size=4)
    dm.processor = base.processor()
    dm.setup("validate")
    batches = []
    for i, batch in enumerate(dm.val_dataloader()):
        if (args.batches is not None and i >= args.batches) or (args.model and i >= 1):
            break
        batch = dm.transfer_batch_to_device(dm.on_after_batch_transfer(batch, 0), device, 0)
        noise = torch.randn(batch["images"].shape[0], 6, 2, generator=torch.Generator().manual_seed(i))
        batches.append({**batch, "action_noise": noise.to(device)})
    timing = batches[0]
    others = set(base.experts) - {base.config.planner}

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch "
          f"{torch.__version__}, {torch.get_num_threads()} thread(s), device {device}"
          + (f" ({torch.cuda.get_device_name(device)})" if device.type == "cuda" else ""))
    print(f"fp8 matmul on {device}: {'torch._scaled_mm' if fp8_matmul_available(device) else 'none (cast round trip)'}")
    print(f"val samples: {sum(b['images'].shape[0] for b in batches)}; timing batch: {timing['images'].shape[0]}")
    rows, speed = {}, {}
    for mode in modes:
        policy = copy.deepcopy(base)
        layers = quantize_frozen(policy, mode)
        with torch.no_grad():
            if not args.model:
                rows[mode] = evaluate(policy, batches)
            encode = best_of(lambda: policy.run(timing, others), args.repeats, device)
            plan = best_of(lambda: policy.plan(timing), args.repeats, device)
        speed[mode] = (encode, plan)
        print(f"{mode}: {len(layers)} layers quantized; encode {encode * 1e3:.0f} ms, plan {plan * 1e3:.0f} ms")

    if not rows:
        print("\n| frozen experts | encode (ms) | plan (ms) |\n|---|---|---|")
        for mode, (encode, plan) in speed.items():
            print(f"| {mode} | {encode * 1e3:.0f} | {plan * 1e3:.0f} |")
    header = "| frozen experts | setting | UniAD L2 avg (m) | UniAD col avg (%) | ST-P3 L2 avg (m) | " \
             "ST-P3 col avg (%) | encode (ms) | plan (ms) |"
    if rows:
        print("\n" + header)
        print("|" + "---|" * (header.count("|") - 1))
    for mode, results in rows.items():
        for setting, per in results.items():
            cells = [f"{per[p]['L2_avg']:.4f} | {100 * per[p]['col_avg']:.2f}" for p in ("uniad", "stp3")]
            print(f"| {mode} | {setting} | {' | '.join(cells)} | {speed[mode][0] * 1e3:.0f} | "
                  f"{speed[mode][1] * 1e3:.0f} |")

    ref = rows.get("none")
    result = []
    for mode in modes[1:]:
        for source, setting in PLANNER_SOURCES.items() if ref else ():
            tag = "ego" if source == "gt" else "noego"
            for protocol in PROTOCOLS:
                got, base_m = rows[mode][setting][protocol], ref[setting][protocol]
                result.append(f"{mode}_{protocol}_{tag}_l2_ratio={got['L2_avg'] / base_m['L2_avg']:.4f}")
                result.append(f"{mode}_{protocol}_{tag}_col_diff_pts={100 * (got['col_avg'] - base_m['col_avg']):.2f}")
        result.append(f"{mode}_encode_speed_ratio={speed['none'][0] / speed[mode][0]:.3f}")
        result.append(f"{mode}_plan_speed_ratio={speed['none'][1] / speed[mode][1]:.3f}")
    print("RESULT " + " ".join(result))


if __name__ == "__main__":
    main()
