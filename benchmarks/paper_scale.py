"""VLGA-Base / -Large at the paper's size on CPU, shape only: parameters, FLOPs, a per-GPU memory model.

Usage: python benchmarks/paper_scale.py [--models base large] [--image 544 960] [--text-tokens 680]

Every model is built under FakeTensorMode from configs/model/vlga_{base,large}.yaml with its weight files
dropped (random init never materialises), micro-batch 1, 6 views. Per model and step (geometry stage, joint
stage: forward + backward with the stage's freezing and each config's gradient checkpointing; plan(): cached
prefix + 10 Euler steps):

- parameters per part, trainable vs frozen, against the published counts;
- FLOPs from torch.utils.flop_counter.FlopCounterMode, split per part by module. CPU SDPA has no FLOP
  formula in torch, so one is registered here (4·B·H·Lq·Lk·D forward, twice that backward, dense: the
  SDPA backend computes every masked entry); one masked SDPA call is checked against it by hand;
- activation peak: :class:`LiveBytes` follows the storage of every op's output until it is freed, over the
  step under bf16 autocast; activations = the larger of the forward's peak and the step's peak less the
  parameter gradients (modelled on their own). Error bars: CPU autocast casts the same matmul / SDPA
  inputs as CUDA autocast, but CUDA kernels' workspaces (cuBLAS, FlexAttention block masks) and the caching
  allocator's fragmentation are not seen (allow, unmeasured, some 5-15 % on top); SDPA on CPU
  keeps a logsumexp per query as the CUDA kernels do; activations are taken as linear in the micro-batch;
- the memory model per GPU (weights: frozen bf16, trainable fp32; fp32 grads, AdamW m and v, EMA copy)
  for a sharding plan (:class:`ShardingPlan`: DDP, FSDP as one unit, FSDP per layer, and the shipped FSDP2
  plan of :mod:`vlga.sharding`) and the verdict for the plan each config ships: peak GB per GPU, the largest
  micro-batch under 80 GB, step time at 40 % MFU of 989 TFLOP/s;
- host RAM per rank to resume the joint stage: the checkpoint's fp32 weights, AdamW m, v and EMA, whole on
  every rank from one ``.ckpt``, one shard per rank from ShardedStrategy's DCP directory.

A weightless build tokenizes with the generated demo tokenizer, whose prompt has about 707 text tokens;
Qwen's would have about 680 (2,588 characters of system and user prompt at ~4.3 characters per token, digits
one token each, plus the chat template and view tags: an estimate). ``--text-tokens`` pads a shorter prompt
up to that count, so the figures do not hinge on the tokenizer.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import weakref
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from torch._subclasses.fake_tensor import FakeTensorMode
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_leaves
from torch.utils.flop_counter import (FlopCounterMode, register_flop_formula, sdpa_backward_flop_count,
                                      sdpa_flop_count)

from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy, load_policy_config, without_weights
from vlga.training.stage import Stage

ROOT = Path(__file__).resolve().parents[1]
MODELS = {"base": ROOT / "configs/model/vlga_base.yaml", "large": ROOT / "configs/model/vlga_large.yaml",
          "tiny": ROOT / "configs/model/tiny.yaml"}  # tiny: the CI smoke test
#: Published parameter counts: Qwen3-VL-2B / 8B (language model + vision tower), DVGT-2.
PUBLISHED = {"base": {"understanding": 2_127_532_032, "geometry.backbone": 1_210_261_504},
             "large": {"understanding": 8_767_123_696, "geometry.backbone": 1_210_261_504}}
STAGES = {"geometry": Stage({"geometry.pointmap": 1.0}, ["geometry.*"]),
          "joint": Stage({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["geometry.*", "action.*"])}
PEAK_FLOPS, MFU, GPU_GB, NUM_GPUS = 989e12, 0.40, 80.0, 8
GB = 1e9
#: Parts of the policy, most specific first: module path under ``mot.experts`` -> row name.
PARTS = (("understanding.visual", "U vision tower"), ("understanding", "U decoder"), ("perception", "P"),
         ("geometry.backbone", "G backbone (DVGT-2)"), ("geometry.pointmap_decoder", "G pointmap decoder"),
         ("geometry", "G expert + projector"), ("action", "A"))

aten = torch.ops.aten


@register_flop_formula(aten._scaled_dot_product_flash_attention_for_cpu)
def _cpu_sdpa_flop(query_shape, key_shape, value_shape, *args, out_shape=None, **kwargs) -> int:
    return sdpa_flop_count(query_shape, key_shape, value_shape)


@register_flop_formula(aten._scaled_dot_product_flash_attention_for_cpu_backward)
def _cpu_sdpa_backward_flop(grad_out_shape, query_shape, key_shape, value_shape, *args, out_shape=None,
                            **kwargs) -> int:
    return sdpa_backward_flop_count(grad_out_shape, query_shape, key_shape, value_shape)


def check_sdpa_formula() -> None:
    """One masked CPU SDPA call, counted by the registered formula and by hand (4·B·H·Lq·Lk·D)."""
    b, h, lq, lk, d = 1, 4, 96, 160, 64
    with FakeTensorMode():
        q, k, v = torch.randn(b, h, lq, d), torch.randn(b, h, lk, d), torch.randn(b, h, lk, d)
        mask = torch.ones(b, 1, lq, lk, dtype=torch.bool)
        with FlopCounterMode(display=False) as counter:
            torch.nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    counted, by_hand = counter.get_total_flops(), 4 * b * h * lq * lk * d
    if counted != by_hand:
        raise SystemExit(f"SDPA FLOP formula: counted {counted}, by hand {by_hand}")
    print(f"SDPA check: one masked CPU SDPA call counts {counted} FLOPs = 4·B·H·Lq·Lk·D")


# --- building -------------------------------------------------------------------------------------------
class Step(torch.nn.Module):
    """The policy under one root module that runs the step, so FlopCounterMode names every module by its
    path below ``Step.policy`` whichever module a step enters first."""

    def __init__(self, policy: VLGAPolicy):
        super().__init__()
        self.policy = policy

    def forward(self, fn: Callable[[], torch.Tensor | None]) -> torch.Tensor | None:
        return fn()


def build(model: str, mode: FakeTensorMode) -> VLGAPolicy:
    config = without_weights(load_policy_config(MODELS[model]))
    config = dataclasses.replace(config, mot=dataclasses.replace(config.mot, attention_backend="sdpa"))
    with mode:
        return VLGAPolicy(config)


def pad_text(batch: dict, text_tokens: int) -> dict:
    """Append text tokens (continuing the M-RoPE positions) until the prompt has ``text_tokens`` of them."""
    ids, valid = batch["input_ids"], batch["attention_mask"]
    visual, pos = batch["visual_mask"], batch["position_ids"]
    extra = text_tokens - int((valid & ~visual).sum(1).max())
    if extra <= 0:
        return batch
    b = ids.shape[0]
    start = pos.amax(dim=(1, 2)) + 1
    more_pos = (start[:, None] + torch.arange(extra)[None]).unsqueeze(1).expand(b, 3, extra)
    return {**batch, "input_ids": torch.cat([ids, ids[:, -1:].expand(b, extra)], 1),
            "attention_mask": torch.cat([valid, torch.ones(b, extra, dtype=torch.bool)], 1),
            "visual_mask": torch.cat([visual, torch.zeros(b, extra, dtype=torch.bool)], 1),
            "position_ids": torch.cat([pos, more_pos], 2)}


def fake_batch(policy: VLGAPolicy, mode: FakeTensorMode, image_hw: tuple[int, int], text_tokens: int
               ) -> tuple[dict, dict[str, int]]:
    """The processed random batch as fake tensors, and its prompt's text / image token counts."""
    batch = pad_text(policy.processor()(random_batch(1, image_hw)), text_tokens)
    tokens = {"U text": int((batch["attention_mask"] & ~batch["visual_mask"]).sum()),
              "U image": int(batch["visual_mask"].sum())}
    return {k: mode.from_tensor(v) if torch.is_tensor(v) else v for k, v in batch.items()}, tokens


# --- counting -------------------------------------------------------------------------------------------
def part_of(path: str) -> str | None:
    """'mot.experts.geometry.backbone.x' -> 'G backbone (DVGT-2)'; None outside the experts."""
    prefix = "mot.experts."
    if not path.startswith(prefix):
        return None
    rest = path[len(prefix):]
    for key, row in PARTS:
        if rest == key or rest.startswith(key + "."):
            return row
    return None


def parameters(policy: VLGAPolicy) -> dict[str, list[int]]:
    """row -> [trainable, frozen] parameter counts under the current requires_grad."""
    counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for name, p in policy.named_parameters():
        counts[part_of(name)][0 if p.requires_grad else 1] += p.numel()
    return dict(counts)


#: Parts called as modules of their own: their inclusive count is the part's.
CALLED_PARTS = ("understanding.visual", "geometry.backbone", "geometry.pointmap_decoder")


def flops_by_part(counter: FlopCounterMode, policy: VLGAPolicy) -> dict[str, int]:
    """FLOPs per row. The MoT runs the experts' layers through their sub-modules, never the expert module
    itself, so a part's count is its called module's (CALLED_PARTS) or the sum over its leaf modules; the
    rest of the total (joint attention, RoPE, losses) is the MoT's row."""
    totals = {name: sum(ops.values()) for name, ops in counter.get_flop_counts().items()}
    rows: dict[str, int] = defaultdict(int)
    for path in CALLED_PARTS:
        rows[part_of(f"mot.experts.{path}")] += totals.get(f"Step.policy.mot.experts.{path}", 0)
    inside_called = tuple(f"mot.experts.{path}." for path in CALLED_PARTS)
    for path, module in policy.named_modules():
        if next(module.children(), None) is None and not (path + ".").startswith(inside_called):
            row = part_of(path)
            if row is not None:
                rows[row] += totals.get(f"Step.policy.{path}", 0)
    rows["joint attention + RoPE (MoT), losses"] = counter.get_total_flops() - sum(rows.values())
    return dict(rows)


class LiveBytes(TorchDispatchMode):
    """Bytes of the tensor storages created under it that are still alive, and their peak: every op's outputs
    are followed by their storage (views and in-place results share one) until the storage is freed."""

    def __init__(self):
        super().__init__()
        self.live = self.peak = 0
        self._alive: dict[int, weakref.ref] = {}

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        for t in tree_leaves(out):
            if isinstance(t, torch.Tensor):
                self._follow(t.untyped_storage())
        return out

    def _follow(self, storage) -> None:
        key = id(storage)
        if key in self._alive and self._alive[key]() is storage:
            return
        size = storage.nbytes()

        def freed(_, key=key, size=size) -> None:
            self._alive.pop(key, None)
            self.live -= size

        self._alive[key] = weakref.ref(storage, freed)
        self.live += size
        self.peak = max(self.peak, self.live)


@dataclass
class Measured:
    flops: dict[str, int]
    activation_bytes: int
    seconds: float


def measure(policy: VLGAPolicy, forward: Callable[[], torch.Tensor | None]) -> Measured:
    """FLOPs and activation peak of ``forward`` (and of the backward of the loss it returns, if any).

    The activation peak is the larger of the forward's peak and the whole step's peak less the parameter
    gradients it created (those are in the memory model's own row)."""
    t0 = time.perf_counter()
    live = LiveBytes()
    root = Step(policy)
    with FlopCounterMode(display=False) as counter, live:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            loss = root(forward)
        forward_peak = live.peak
        if loss is not None:
            loss.backward()
    grads = sum(p.grad.numel() * p.grad.element_size() for p in policy.parameters() if p.grad is not None)
    for p in policy.parameters():
        p.grad = None
    return Measured(flops_by_part(counter, policy), max(forward_peak, live.peak - grads), time.perf_counter() - t0)


# --- memory model ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShardingPlan:
    """How parameters and their training state are laid out over ``world`` GPUs.

    shard: FSDP (weights, grads, AdamW and EMA split over the world) or DDP (replicated, plus DDP's gradient
    buckets, one fp32 copy of the trainable grads). gathered_fraction: the largest share of all parameters
    one FSDP unit all-gathers at once (with its unsharded grads in backward), times the units in flight
    (1.0: the whole model is one unit, as Lightning's FSDPStrategy without an auto-wrap policy does).
    Gathered weights are counted at their stored precision (no FSDP mixed-precision casts).
    """

    name: str
    world: int
    shard: bool
    gathered_fraction: float = 0.0
    #: vlga.sharding's FSDP2 plan: one unit per expert block of each MoT layer (``layers_in_flight`` MoT
    #: layers gathered at once), a unit per trained part outside the layers (the pointmap decoder is the
    #: largest), the frozen rest (vision tower, DVGT-2, P's front end) whole on every GPU. The parts run
    #: before (projector) or after (decoder) the MoT layers, forward and backward: the larger of the two
    #: gathers is counted, with its fp32 grads.
    block_units: bool = False
    layers_in_flight: int = 2


def plans(num_layers: int) -> list[ShardingPlan]:
    return [ShardingPlan("DDP x8", NUM_GPUS, False),
            ShardingPlan("FSDP x8, one unit (FSDPStrategy, no wrap)", NUM_GPUS, True, 1.0),
            ShardingPlan("FSDP x8, per MoT layer (2 in flight)", NUM_GPUS, True, 2.0 / num_layers),
            ShardingPlan("FSDP2 x8, vlga.sharding (as shipped)", NUM_GPUS, True, block_units=True)]


@dataclass(frozen=True)
class Split:
    """[trainable, frozen] parameter counts inside the experts' MoT layers (blocks) and outside them (rest)."""

    blocks: tuple[int, int]
    rest: tuple[int, int]
    num_layers: int
    largest_part: int  # trainable parameters of the largest unit outside the layers

    @staticmethod
    def of(policy: VLGAPolicy) -> Split:
        from vlga.sharding import trained_parts

        counts = {"blocks": [0, 0], "rest": [0, 0]}
        for expert in policy.experts.values():
            in_layers = {id(p) for p in expert.layers.parameters()}
            for p in expert.parameters():
                counts["blocks" if id(p) in in_layers else "rest"][0 if p.requires_grad else 1] += p.numel()
        layers = max(e.config.num_layers for e in policy.experts.values())
        parts = [sum(p.numel() for p in m.parameters() if p.requires_grad) for m in trained_parts(policy)]
        return Split(tuple(counts["blocks"]), tuple(counts["rest"]), layers, max(parts, default=0))


def state_bytes(params: dict[str, list[int]], plan: ShardingPlan, split: Split | None = None) -> dict[str, float]:
    """Per-GPU bytes of weights (frozen bf16, trainable fp32), fp32 grads, AdamW m + v, EMA."""
    trainable = sum(t for t, _ in params.values())
    frozen = sum(f for _, f in params.values())
    div = plan.world if plan.shard else 1
    out = {"frozen weights (bf16)": 2 * frozen / div, "trainable weights (fp32)": 4 * trainable / div,
           "grads (fp32)": 4 * trainable / div, "AdamW m, v (fp32)": 8 * trainable / div,
           "EMA (fp32)": 4 * trainable / div}
    if plan.block_units:
        if split is None:
            raise ValueError(f"{plan.name}: the per-block plan needs the layer / rest split")
        (block_t, block_f), (_, rest_f) = split.blocks, split.rest
        out["frozen weights (bf16)"] = 2 * block_f / div + 2 * rest_f
        layers = (plan.layers_in_flight / split.num_layers) * (2 * block_f + 8 * block_t)
        out["FSDP gathered units"] = max(layers, 8 * split.largest_part) * (1 - 1 / div)
    elif plan.shard:  # a gathered unit holds its full weights and, in backward, its full fp32 grads
        out["FSDP gathered unit"] = plan.gathered_fraction * (2 * frozen + 8 * trainable) * (1 - 1 / div)
    else:
        out["DDP grad buckets"] = 4 * trainable
    return out


def peak_gb(params: dict[str, list[int]], plan: ShardingPlan, activation_bytes: int, micro_batch: int,
            split: Split | None = None) -> float:
    return (sum(state_bytes(params, plan, split).values()) + micro_batch * activation_bytes) / GB


def max_micro_batch(params: dict[str, list[int]], plan: ShardingPlan, activation_bytes: int,
                    split: Split | None = None) -> int:
    fixed = sum(state_bytes(params, plan, split).values())
    return max(0, int((GPU_GB * GB - fixed) // max(activation_bytes, 1)))


def resume_host_bytes(params: dict[str, list[int]], world: int) -> float:
    """Host bytes one rank reads to resume: the checkpoint's trained weights, AdamW m and v and the EMA, fp32
    (frozen weights are reloaded from their own files, not the checkpoint). ``world`` 1: a whole-tensor
    ``.ckpt`` that every rank reads (DDP); ``world`` N: ShardedStrategy's DCP directory, one shard per rank."""
    return 16 * sum(t for t, _ in params.values()) / world


def seconds_at_mfu(flops: float) -> float:
    return flops / (MFU * PEAK_FLOPS)


# --- report ---------------------------------------------------------------------------------------------
def run_model(model: str, image_hw: tuple[int, int], text_tokens: int) -> dict[str, float]:
    mode = FakeTensorMode()
    policy = build(model, mode)
    batch, tokens = fake_batch(policy, mode, image_hw, text_tokens)
    layers = max(e.config.num_layers for e in policy.experts.values())
    print(f"\n=== VLGA-{model.capitalize()} ({MODELS[model].relative_to(ROOT)}, weights dropped, sdpa): "
          f"micro-batch 1, 6 x 3 x {image_hw[0]} x {image_hw[1]}, prompt {tokens}, {layers} MoT layers")
    out: dict[str, float] = {}
    results: dict[str, tuple[dict[str, list[int]], Measured]] = {}
    splits: dict[str, Split] = {}
    for stage_name, stage in STAGES.items():
        stage.apply(policy)
        params = parameters(policy)
        splits[stage_name] = Split.of(policy)

        with mode:
            results[stage_name] = (params, measure(policy, lambda: policy.losses(batch, stage.active)[0]))
    params_joint = results["joint"][0]
    with mode:
        results["plan"] = (params_joint, measure(policy, lambda: policy.plan(batch) and None))

    print(f"\n{'part':34s}{'trainable (joint)':>20s}{'frozen (joint)':>18s}{'published':>16s}")
    for _, row in PARTS:
        t, f = params_joint.get(row, [0, 0])
        print(f"{row:34s}{t:>20,d}{f:>18,d}")
    u = sum(sum(params_joint.get(r, [0, 0])) for r in ("U vision tower", "U decoder"))
    backbone = sum(params_joint.get("G backbone (DVGT-2)", [0, 0]))
    checks = (("U total", u, "understanding"), ("DVGT-2 backbone", backbone, "geometry.backbone"))
    for label, value, key in checks:
        published = PUBLISHED.get(model, {}).get(key, 0)
        print(f"{label:34s}{value:>38,d}{published:>16,d}  {'equal' if value == published else 'DIFFERS'}")
    total = sum(sum(v) for v in params_joint.values())
    print(f"{'all parameters':34s}{total:>38,d}")

    rows = [r for _, r in PARTS] + ["joint attention + RoPE (MoT), losses"]
    print(f"\n{'TFLOP per sample':34s}" + "".join(f"{s:>14s}" for s in results))
    for row in rows:
        print(f"{row:34s}" + "".join(f"{m.flops.get(row, 0) / 1e12:>14.2f}" for _, m in results.values()))
    totals = {s: sum(m.flops.values()) for s, (_, m) in results.items()}
    print(f"{'total':34s}" + "".join(f"{t / 1e12:>14.2f}" for t in totals.values()))
    print(f"{'activation peak (GB, bf16 autocast)':34s}"
          + "".join(f"{m.activation_bytes / GB:>14.2f}" for _, m in results.values()))
    print(f"{'CPU seconds to trace':34s}" + "".join(f"{m.seconds:>14.1f}" for _, m in results.values()))

    for stage_name in STAGES:
        params, m = results[stage_name]
        print(f"\nmemory model per GPU, {stage_name} stage, micro-batch 1 (GB)")
        for plan in plans(layers):
            parts = state_bytes(params, plan, splits[stage_name])
            detail = ", ".join(f"{k} {v / GB:.1f}" for k, v in parts.items())
            print(f"  {plan.name:42s} {peak_gb(params, plan, m.activation_bytes, 1, splits[stage_name]):7.1f}"
                  f"  = {detail}, activations {m.activation_bytes / GB:.1f}")
    shipped = plans(layers)[0 if model == "base" else -1]
    for stage_name in STAGES:
        params, m = results[stage_name]
        peak = peak_gb(params, shipped, m.activation_bytes, 1, splits[stage_name])
        fits = max_micro_batch(params, shipped, m.activation_bytes, splits[stage_name])
        print(f"VERDICT {model} {stage_name}: {shipped.name} predicts {peak:.1f} GB per GPU at micro-batch 1 "
              f"({'fits' if peak <= GPU_GB else 'does NOT fit'} 80 GB); "
              f"largest micro-batch under 80 GB: {fits}; "
              f"step {seconds_at_mfu(totals[stage_name]) * 1e3:.0f} ms per sample at 40 % MFU of 989 TFLOP/s")
    whole_gb, shard_gb = (resume_host_bytes(params_joint, w) / GB for w in (1, NUM_GPUS))
    print(f"VERDICT {model} resume, joint stage: host RAM per rank {whole_gb:.1f} GB reading one whole-tensor .ckpt, "
          f"{shard_gb:.1f} GB reading ShardedStrategy's per-rank shards (x{NUM_GPUS}; weights, AdamW, EMA in fp32)")
    print(f"VERDICT {model} plan(): {totals['plan'] / 1e12:.2f} TFLOP, "
          f"{seconds_at_mfu(totals['plan']) * 1e3:.1f} ms at 40 % MFU (cached prefix + 10 Euler steps)")
    joint_params, joint_m = results["joint"]
    out.update({
        "u_params": u, "geometry_tflop": totals["geometry"] / 1e12, "joint_tflop": totals["joint"] / 1e12,
        "joint_peak_gb": peak_gb(joint_params, shipped, joint_m.activation_bytes, 1, splits["joint"]),
        "max_microbatch_80gb": max_micro_batch(joint_params, shipped, joint_m.activation_bytes, splits["joint"]),
        "plan_ms_pred": seconds_at_mfu(totals["plan"]) * 1e3,
        "resume_host_gb_whole": whole_gb, "resume_host_gb_sharded": shard_gb,
    })
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["base", "large"], choices=list(MODELS))
    ap.add_argument("--image", nargs=2, type=int, default=(544, 960), metavar=("H", "W"))
    ap.add_argument("--text-tokens", type=int, default=680)
    args = ap.parse_args()
    torch.manual_seed(0)
    check_sdpa_formula()
    found = {m: run_model(m, tuple(args.image), args.text_tokens) for m in args.models}
    fields = []
    for m, values in found.items():
        for k, v in values.items():
            if m != "base" and k not in ("u_params", "joint_peak_gb", "resume_host_gb_whole", "resume_host_gb_sharded"):
                continue
            fields.append(f"{m}_{k}={v:.2f}" if isinstance(v, float) else f"{m}_{k}={v}")
    print("RESULT " + " ".join(fields))


if __name__ == "__main__":
    main()
