"""Every CUDA-only path of vlga on one GPU, one PASS / FAIL line per check, within a fixed time budget.

Usage: python benchmarks/gpu_paper_scale.py [--model base] [--budget-s 460] [--steps 3]
       python benchmarks/gpu_paper_scale.py --dry-run   # every check at tiny size on the CPU: the script works

Checks, in this order, each with a time cap (CAPS_S). One starts only while the budget has its cap left,
else it FAILs as skipped; one running past its cap is stopped and FAILs, so the script never overruns.

- ``agent``: ``VLGAAgent`` on ``cuda`` in bf16 autocast against the same agent on the CPU in float32: the
  tiny model (configs/model/tiny.yaml, random weights, exported to safetensors), the embedded world's route 0
  at the demo rig and size, both agents fed the same sensor input every tick, the flow started from the same
  noise (``batch["action_noise"]``). PASS: every waypoint of every tick within AGENT_TOL of the float32 plan,
  and that tolerance below what another noise changes (so the comparison can fail).
- ``flex``: compiled FlexAttention against SDPA on the same weights and batch (``MoTConfig.attention_backend``
  switched on one policy): the tiny model in float32 at the paper's input (6 x 544 x 960: thousands of
  tokens, many 128-token blocks of the block mask), the plan, the joint loss and its gradients. PASS within
  FLEX_TOL (float32: only the attention's summation order differs).
- ``memory_geometry`` / ``memory_joint``: a VLGA-Base step of that stage at the paper's input, micro-batch 1,
  random weights (frozen parts bf16, trainable fp32, AdamW, an fp32 EMA copy, bf16 autocast, the config's
  attention backend): ``torch.cuda.max_memory_allocated`` against benchmarks/paper_scale.py's memory model
  for one GPU (traced on the CPU in a side process while the checks before it run). PASS: measured /
  predicted within [1 / MEMORY_FACTOR, MEMORY_FACTOR]. Step time and MFU (paper_scale's FLOP count, dense
  attention) are reported.
- ``plan``: plan() of the joint policy, cached prefix and full recompute, median ms. PASS: finite and the
  cache faster; printed beside paper_scale's 40 %-MFU estimate.
- ``flex_base``: the same policy's plan under FlexAttention and SDPA in bf16. PASS within FLEX_BASE_TOL and
  below what another noise changes.

Ends with ``RESULT pass=N fail=M ...``; exit status 0 when every check passes, 1 otherwise, 2 (one line)
without CUDA. ``--dry-run`` runs every check on the CPU with the tiny model at the demo size (eager
FlexAttention; the peak is counted from the live CPU tensors, there is no allocator to ask), never a GPU
verdict.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import gc
import math
import multiprocessing
import signal
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paper_scale import (  # noqa: E402  (the CPU model this script checks)
    MODELS, PEAK_FLOPS, STAGES, LiveBytes, ShardingPlan, fake_batch, measure, pad_text, parameters,
    seconds_at_mfu, state_bytes,
)
from paper_scale import build as fake_build  # noqa: E402

from vlga.checkpoints import export_safetensors  # noqa: E402
from vlga.closed_loop.agent import VLGAAgent  # noqa: E402
from vlga.data.random_batch import random_batch  # noqa: E402
from vlga.policy import VLGAPolicy, load_policy_config, without_weights  # noqa: E402
from vlga.sim.routes import global_plan, make_route, plan_sample_ids  # noqa: E402
from vlga.sim.sensors import SensorSuite  # noqa: E402
from vlga.sim.world import SimWorld  # noqa: E402

PAPER_HW, PAPER_TEXT_TOKENS = (544, 960), 680
DEMO_HW = (96, 192)
DT_S = 0.05
AGENT_TICKS = 10
#: Seconds each check may take on an H100 (estimates, not yet measured on one). They sum to 430 of the default
#: 460 s budget, which starts after the imports, so the whole command stays under 8 minutes. ``flex`` and the
#: memory checks include compiling FlexAttention for each new shape, the memory checks building VLGA-Base.
CAPS_S = {"agent": 40, "flex": 90, "memory_geometry": 110, "memory_joint": 110, "plan": 50, "flex_base": 30}
#: bf16 keeps 8 significant bits (relative rounding 2^-9); autocast rounds every matmul input (fp32
#: accumulation) through U's tower, P, G and the MoT layers, and A's 10 Euler steps add up what each step
#: gets wrong. On the CPU (``--dry-run``) the bf16 plan came within 0.6 % of its largest waypoint of the
#: float32 one (8.5e-2 m of 14 m, random weights); the bound, rtol of the largest |waypoint| plus atol in
#: metres, gives CUDA's kernels (other summation orders, flash attention) 3x that, and stays an order of
#: magnitude below what another ε changes (2.4 m).
AGENT_TOL = {"rtol": 2e-2, "atol": 2e-2}
#: float32 both ways; FlexAttention's and SDPA's kernels differ only in summation order and online softmax:
#: relative differences of 1e-6 expected, bounded at 1e-4 (relative L2 over all outputs / gradients).
FLEX_TOL = 1e-4
#: A CPU is this many times slower than an H100 host for the dry run's caps (tiny model, 2 shared cores).
DRY_RUN_CAP_SCALE = 10
#: Two bf16 runs that differ only in the attention kernel (each rounds its softmax weights and output its own
#: way), through 28 MoT layers and 10 Euler steps: held to the agent's bound of bf16 against float32, as each
#: run is within that of the float32 plan. The dry run (tiny, eager FlexAttention on the CPU) differed by
#: 4.5e-3 m of 17 m.
FLEX_BASE_TOL = AGENT_TOL
#: paper_scale's state bytes are exact counts; its activation peak is a CPU trace without CUDA workspaces or
#: the allocator's block rounding (it allows 5-15 % for those). For Base the states are ~83 % of the peak,
#: so 1.25 on the whole lets the step's own memory reach about 2.5x the model's activations: the verdict is
#: on the peak a user plans for, and the line also prints states and step memory apart.
MEMORY_FACTOR = 1.25


class CheckTimeout(Exception):
    """A check ran past its cap."""


@dataclasses.dataclass
class Settings:
    device: torch.device
    model: str  # the paper-scale model: base (large when it fits) or tiny (dry run)
    image_hw: tuple[int, int]
    text_tokens: int  # 0: the prompt as it comes (the tiny model's dry run)
    flex_hw: tuple[int, int]
    steps: int
    warmup: int
    dry_run: bool

    @property
    def cap_scale(self) -> int:
        return DRY_RUN_CAP_SCALE if self.dry_run else 1

    @property
    def autocast(self) -> contextlib.AbstractContextManager:
        return torch.autocast(self.device.type, dtype=torch.bfloat16)


# --- shared helpers -------------------------------------------------------------------------------------
def synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def median_ms(fn: Callable[[], Any], steps: int, warmup: int, device: torch.device) -> float:
    for _ in range(warmup):
        fn()
    synchronize(device)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        fn()
        synchronize(device)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def noise(seed: int, batch_size: int = 1) -> torch.Tensor:
    """The flow's start ε (B, 6, 2), the same on every device."""
    return torch.randn(batch_size, 6, 2, generator=torch.Generator().manual_seed(seed))


def model_batch(policy: VLGAPolicy, s: Settings, image_hw: tuple[int, int], text_tokens: int) -> dict:
    batch = policy.processor()(random_batch(1, image_hw))
    if text_tokens:
        batch = pad_text(batch, text_tokens)
    batch["action_noise"] = noise(1)
    return {k: v.to(s.device) if torch.is_tensor(v) else v for k, v in batch.items()}


def set_backend(policy: VLGAPolicy, backend: str) -> None:
    """The MoT reads its attention backend at every forward: one policy, both kernels, the same weights."""
    policy.mot.config.attention_backend = backend


def relative_l2(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.double() - b.double()).norm() / b.double().norm().clamp_min(1e-30))


def plan_tolerance(reference: np.ndarray, tol: dict[str, float]) -> float:
    return tol["atol"] + tol["rtol"] * float(np.abs(reference).max())


# --- (a) the agent --------------------------------------------------------------------------------------
class FixedNoisePlanner:
    """The agent's planner with ``action_noise`` set, so both devices integrate the flow from the same ε."""

    def __init__(self, planner: Any, start: torch.Tensor):
        self.planner, self.start = planner, start
        self.last_batch: dict[str, torch.Tensor] | None = None

    def plan(self, batch: dict[str, torch.Tensor], ego_status_source: str) -> torch.Tensor:
        self.last_batch = batch
        return self.planner.plan({**batch, "action_noise": self.start}, ego_status_source)


class FixedNoiseAgent(VLGAAgent):
    def _load_planner(self) -> FixedNoisePlanner:
        return FixedNoisePlanner(super()._load_planner(), noise(0).to(self.device))


def check_agent(s: Settings, tmp: Path) -> tuple[bool, str, dict]:
    tiny = MODELS["tiny"]
    torch.manual_seed(0)
    export_safetensors(VLGAPolicy(load_policy_config(str(tiny))), tmp / "tiny.safetensors")
    route = make_route(0, 0, 20)
    gps, world_plan = global_plan(route)
    keep = plan_sample_ids(route.xy, route.options)
    agents = {}
    for name, device, dtype in (("reference", "cpu", "float32"), ("device", s.device.type, "bfloat16")):
        conf = tmp / f"{name}.yaml"
        conf.write_text(f"checkpoint: tiny.safetensors\nplanner_config: {tiny}\nrig: synth\nimage_size: "
                        f"[{DEMO_HW[0]}, {DEMO_HW[1]}]\njpeg_quality: 90\ndevice: {device}\ndtype: {dtype}\n")
        agent = FixedNoiseAgent("localhost", 2000)
        agent.set_global_plan([gps[i] for i in keep], [world_plan[i] for i in keep])
        agent.setup(str(conf))
        agents[name] = agent
    ref, dut = agents["reference"], agents["device"]
    placed = {p.device.type for p in dut.planner.planner.policy.parameters()}
    if placed != {s.device.type}:
        return False, f"the agent's policy is on {sorted(placed)}, not {s.device.type}", {}
    suite = SensorSuite(ref.sensors(), gnss_noise_std_deg=0.0, seed=0)
    world = SimWorld(route)
    worst, worst_tol = 0.0, math.inf
    for _ in range(AGENT_TICKS):
        data = suite.read(world)
        control = ref.run_step(data, world.time_s)
        dut.run_step(data, world.time_s)
        diff = float(np.abs(ref.planned_trajectory - dut.planned_trajectory).max())
        tol = plan_tolerance(ref.planned_trajectory, AGENT_TOL)
        if diff - tol > worst - worst_tol:
            worst, worst_tol = diff, tol
        world.tick(control, DT_S)
    # What another ε changes in the float32 plan of the last tick: the tolerance must be well below it.
    other = ref.planner.planner.plan({**ref.planner.last_batch, "action_noise": noise(7)}, ref.cfg.ego_status_source)
    spread = float(np.abs(other[0].numpy() - ref.planned_trajectory).max())
    ok = worst <= worst_tol < spread
    detail = (f"{AGENT_TICKS} ticks, max |bf16 {s.device.type} - fp32 cpu| {worst:.2e} m (tolerance "
              f"{worst_tol:.2e} m = {AGENT_TOL['atol']} m + {AGENT_TOL['rtol']} x max |waypoint|); another noise "
              f"moves the plan {spread:.2e} m")
    for agent in agents.values():
        agent.destroy()
    return ok, detail, {"agent_max_diff_m": worst, "agent_tol_m": worst_tol, "agent_noise_spread_m": spread}


# --- (b) FlexAttention against SDPA, float32 ------------------------------------------------------------
def fresh_compile_cache() -> None:
    """Forget earlier checks' compiled FlexAttention graphs: dynamo compiles one per shape (dynamic=False)
    up to its cache limit, then runs flex_attention eagerly; each model starts as a new process would."""
    torch._dynamo.reset()


def check_flex(s: Settings) -> tuple[bool, str, dict]:
    fresh_compile_cache()
    torch.manual_seed(0)
    policy = VLGAPolicy(load_policy_config(str(MODELS["tiny"]))).to(s.device)
    joint = STAGES["joint"]
    joint.apply(policy)
    batch = model_batch(policy, s, s.flex_hw, 0)
    tokens = int(batch["attention_mask"].sum())
    out = {}
    for backend in ("sdpa", "flex"):
        set_backend(policy, backend)
        policy.eval()
        with torch.no_grad():
            traj = policy.plan(batch)["trajectory"].float()
        policy.train()
        torch.manual_seed(2)  # the flow loss draws its t and ε: the same draws for both kernels
        # FlexAttention has no CPU backward: the dry run compares the forward only.
        with torch.set_grad_enabled(s.device.type == "cuda"):
            loss = policy.losses(batch, joint.active)[0]
        out[backend] = {"plan": traj, "loss": loss.detach()}
        if loss.requires_grad:
            loss.backward()
            out[backend]["grads"] = torch.cat([p.grad.flatten() for p in policy.parameters() if p.grad is not None])
            policy.zero_grad(set_to_none=True)
    errors = {name: relative_l2(out["flex"][name], ref) for name, ref in out["sdpa"].items()}
    ok = all(e <= FLEX_TOL for e in errors.values())
    detail = (f"tiny, float32, {s.flex_hw[0]}x{s.flex_hw[1]} ({tokens} U tokens): relative L2 flex vs sdpa "
              + ", ".join(f"{k} {v:.1e}" for k, v in errors.items()) + f" (tolerance {FLEX_TOL:.0e})"
              + ("" if "grads" in errors else "; gradients not compared (no FlexAttention backward on CPU)"))
    return ok, detail, {f"flex_{k}_rel": v for k, v in errors.items()}


# --- (c) memory against paper_scale's model -------------------------------------------------------------
def predict(model: str, step: str, image_hw: tuple[int, int], text_tokens: int) -> dict[str, float]:
    """paper_scale's memory model of one GPU (no DDP buckets, nothing gathered) and FLOPs of one ``step``
    (a stage's training step, or ``plan``: the joint policy's plan()) at micro-batch 1. Runs in a side
    process: the trace is CPU work."""
    torch.set_num_threads(2)
    from torch._subclasses.fake_tensor import FakeTensorMode

    mode = FakeTensorMode()
    policy = fake_build(model, mode)
    stage = STAGES["joint" if step == "plan" else step]
    stage.apply(policy)
    batch, _ = fake_batch(policy, mode, image_hw, text_tokens)
    with mode:
        m = measure(policy, (lambda: policy.plan(batch) and None) if step == "plan"
                    else (lambda: policy.losses(batch, stage.active)[0]))
    states = state_bytes(parameters(policy), ShardingPlan("1 GPU", 1, shard=True))
    return {"states": sum(states.values()), "grads": states["grads (fp32)"],
            "activations": float(m.activation_bytes), "flops": float(sum(m.flops.values()))}


def build_paper_policy(s: Settings, stage: str) -> VLGAPolicy:
    """Random weights built on the device, the stage's frozen parameters cast to bf16 as the memory model
    assumes, but BatchNorm's (P's ego encoder: batch_norm takes no bf16 weight with a float32 input, and
    autocast leaves its input float32; a few thousand parameters)."""
    fresh_compile_cache()
    config = without_weights(load_policy_config(MODELS[s.model]))
    torch.manual_seed(0)
    with s.device:
        policy = VLGAPolicy(config)
    STAGES[stage].apply(policy)
    for module in policy.modules():
        if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
            continue
        for p in module.parameters(recurse=False):
            if not p.requires_grad:
                p.data = p.data.to(torch.bfloat16)
    return policy


class Trainer:
    """One training step: bf16 autocast forward, backward, AdamW, EMA update (fp32 copies)."""

    def __init__(self, policy: VLGAPolicy, stage: str, s: Settings):
        self.policy, self.stage, self.s = policy, STAGES[stage], s
        self.params = [p for p in policy.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(self.params, lr=5e-5, weight_decay=1e-7)
        self.ema = [p.detach().clone() for p in self.params]

    def step(self, batch: dict) -> None:
        with self.s.autocast:
            loss = self.policy.losses(batch, self.stage.active)[0]
        loss.backward()
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        with torch.no_grad():
            torch._foreach_lerp_(self.ema, self.params, 2e-4)


def peak_bytes(trainer: Trainer, batch: dict, s: Settings) -> tuple[float, float]:
    """(bytes resident before a step: weights, AdamW, EMA, the batch; the step's peak). The CUDA allocator's
    figures; on the CPU (dry run) the live tensors' bytes: the resident ones plus the largest live set of what
    the step creates."""
    if s.device.type == "cuda":
        synchronize(s.device)
        resident = torch.cuda.memory_allocated(s.device)
        torch.cuda.reset_peak_memory_stats(s.device)
        trainer.step(batch)
        synchronize(s.device)
        return float(resident), float(torch.cuda.max_memory_allocated(s.device))
    storages = {}
    for t in [*trainer.policy.parameters(), *trainer.policy.buffers(), *trainer.ema,
              *(v for state in trainer.optimizer.state.values() for v in state.values() if torch.is_tensor(v)),
              *(v for v in batch.values() if torch.is_tensor(v))]:
        storages[t.untyped_storage().data_ptr()] = t.untyped_storage().nbytes()
    live = LiveBytes()
    with live:
        trainer.step(batch)
    resident = float(sum(storages.values()))
    return resident, resident + live.peak


def check_memory(s: Settings, stage: str, prediction, keep: dict) -> tuple[bool, str, dict]:
    policy = build_paper_policy(s, stage)
    trainer = Trainer(policy, stage, s)
    batch = model_batch(policy, s, s.image_hw, s.text_tokens)
    for _ in range(max(s.warmup, 1)):  # the first step creates AdamW's state and compiles the kernels
        trainer.step(batch)
    resident, measured = peak_bytes(trainer, batch, s)
    ms = median_ms(lambda: trainer.step(batch), s.steps, 0, s.device)
    predicted = prediction.get()
    model_peak = predicted["states"] + predicted["activations"]
    ratio = measured / model_peak
    ok = 1 / MEMORY_FACTOR <= ratio <= MEMORY_FACTOR
    fields = {f"{stage}_peak_gb": measured / 1e9, f"{stage}_pred_gb": model_peak / 1e9,
              f"{stage}_resident_gb": resident / 1e9,
              f"{stage}_measured_over_pred": ratio, f"{stage}_step_ms": ms}
    mfu = ""
    if s.device.type == "cuda":
        fields[f"{stage}_mfu"] = predicted["flops"] / (ms / 1e3) / PEAK_FLOPS
        mfu = f", MFU {fields[f'{stage}_mfu']:.1%} of {PEAK_FLOPS / 1e12:.0f} TFLOP/s"
    at_rest = predicted["states"] - predicted["grads"]
    detail = (f"VLGA-{s.model.capitalize()} {stage} step, micro-batch 1, {s.image_hw[0]}x{s.image_hw[1]}: peak "
              f"{measured / 1e9:.3g} GB measured vs {model_peak / 1e9:.3g} GB predicted, ratio {ratio:.2f} (pass "
              f"within x{MEMORY_FACTOR}); resident before the step {resident / 1e9:.3g} GB vs the model's states "
              f"without grads {at_rest / 1e9:.3g}; the step adds {(measured - resident) / 1e9:.3g} GB vs grads + "
              f"activations {(predicted['grads'] + predicted['activations']) / 1e9:.3g}; step {ms:.0f} ms{mfu}")
    if stage == "joint":  # plan() and flex_base reuse the joint policy and its batch
        keep.update(policy=policy, batch=batch)
    return ok, detail, fields


# --- (d) plan() latency, (e) Flex against SDPA at paper scale -------------------------------------------
def check_plan(s: Settings, keep: dict, prediction) -> tuple[bool, str, dict]:
    if "policy" not in keep:
        return False, "no joint policy (memory_joint did not finish)", {}
    policy, batch = keep["policy"].eval(), keep["batch"]

    def plan(cached: bool) -> torch.Tensor:
        with torch.no_grad(), s.autocast:
            return policy.plan(batch, cached=cached)["trajectory"]

    cached = median_ms(lambda: plan(True), s.steps, s.warmup, s.device)
    full = median_ms(lambda: plan(False), s.steps, s.warmup, s.device)
    finite = bool(torch.isfinite(plan(True)).all())
    ok = finite and cached < full
    flops = prediction.get()["flops"]
    detail = (f"VLGA-{s.model.capitalize()} plan(): cached {cached:.1f} ms, full recompute {full:.1f} ms (median "
              f"of {s.steps}), {'finite' if finite else 'NOT finite'}; paper_scale: {flops / 1e12:.3g} TFLOP, "
              f"{seconds_at_mfu(flops) * 1e3:.3g} ms at 40 % MFU")
    fields = {"plan_cached_ms": cached, "plan_full_ms": full, "plan_ms_at_40_mfu": seconds_at_mfu(flops) * 1e3}
    return ok, detail, fields


def check_flex_base(s: Settings, keep: dict) -> tuple[bool, str, dict]:
    if "policy" not in keep:
        return False, "no joint policy (memory_joint did not finish)", {}
    policy, batch = keep["policy"].eval(), keep["batch"]
    configured = policy.mot.config.attention_backend

    def plan(backend: str, start: torch.Tensor) -> np.ndarray:
        set_backend(policy, backend)
        with torch.no_grad(), s.autocast:
            out = policy.plan({**batch, "action_noise": start.to(s.device)})["trajectory"]
        return out.float().cpu().numpy()

    try:
        flex, sdpa = plan("flex", noise(1)), plan("sdpa", noise(1))
        spread = float(np.abs(plan(configured, noise(7)) - (flex if configured == "flex" else sdpa)).max())
    finally:
        set_backend(policy, configured)
    diff = float(np.abs(flex - sdpa).max())
    tol = plan_tolerance(sdpa, FLEX_BASE_TOL)
    ok = diff <= tol < spread
    detail = (f"VLGA-{s.model.capitalize()} plan() in bf16: max |flex - sdpa| {diff:.2e} m (tolerance {tol:.2e} m "
              f"= {FLEX_BASE_TOL['atol']} m + {FLEX_BASE_TOL['rtol']} x max |waypoint|); another noise moves it "
              f"{spread:.2e} m")
    return ok, detail, {"flex_base_max_diff_m": diff}


# --- running --------------------------------------------------------------------------------------------
def _alarm(signum, frame):
    raise CheckTimeout


def run_check(name: str, fn: Callable[[], tuple[bool, str, dict]], s: Settings, deadline: float,
              verdicts: dict, fields: dict) -> None:
    """Run one check under its cap (SIGALRM: a wait on the side process's prediction is stopped too) and
    print its PASS / FAIL line; skipped, as a FAIL, when the budget has less than its cap left."""
    cap = CAPS_S[name] * s.cap_scale
    left = deadline - time.monotonic()
    if left < cap:
        print(f"FAIL {name}: skipped, {left:.0f} s of the budget left and it may take {cap} s", flush=True)
        verdicts[name] = False
        return
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(cap)
    t0 = time.perf_counter()
    try:
        ok, detail, found = fn()
    except CheckTimeout:
        ok, detail, found = False, f"stopped at its {cap} s cap", {}
    except torch.cuda.OutOfMemoryError:
        ok, detail, found = False, "out of memory", {}
    except Exception as exc:  # one check's failure is a FAIL line; the others still run
        text = " ".join(str(exc).split()) or type(exc).__name__
        ok, detail, found = False, f"{type(exc).__name__}: {text[:300]}", {}
    finally:
        signal.alarm(0)
    seconds = time.perf_counter() - t0
    print(f"{'PASS' if ok else 'FAIL'} {name}: {detail} [{seconds:.0f} s]", flush=True)
    verdicts[name] = ok
    fields.update(found)
    fields[f"{name}_s"] = seconds
    gc.collect()
    if s.device.type == "cuda":
        torch.cuda.empty_cache()


def settings(args: argparse.Namespace) -> Settings:
    if args.dry_run:
        return Settings(torch.device("cpu"), "tiny", DEMO_HW, 0, DEMO_HW, steps=1, warmup=1, dry_run=True)
    return Settings(torch.device("cuda"), args.model, PAPER_HW, PAPER_TEXT_TOKENS, PAPER_HW, args.steps,
                    args.warmup, dry_run=False)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="base", choices=["base", "large"])
    ap.add_argument("--budget-s", type=float, default=460.0,
                    help=f"wall-clock budget of all checks (s; x{DRY_RUN_CAP_SCALE} in a dry run, as each cap)")
    ap.add_argument("--steps", type=int, default=3, help="timed repetitions per figure")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--dry-run", action="store_true", help="every check at tiny size on the CPU")
    args = ap.parse_args()
    if args.budget_s <= 0 or args.steps < 1 or args.warmup < 0:
        print(f"error: --budget-s must be positive, --steps at least 1, --warmup at least 0; got {args.budget_s}, "
              f"{args.steps}, {args.warmup}", file=sys.stderr)
        return 2
    if not args.dry_run and not torch.cuda.is_available():
        print("error: gpu_paper_scale needs a CUDA GPU and none is visible; --dry-run runs its checks at tiny "
              "size on the CPU, benchmarks/paper_scale.py the CPU memory model", file=sys.stderr)
        return 2
    s = settings(args)
    budget = args.budget_s * s.cap_scale
    deadline = time.monotonic() + budget
    where = "CPU (dry run, tiny model, demo size)" if s.dry_run else torch.cuda.get_device_name(s.device)
    print(f"{where}, torch {torch.__version__}, budget {budget:.0f} s", flush=True)
    pool = multiprocessing.get_context("spawn").Pool(3)
    try:
        predictions = {step: pool.apply_async(predict, (s.model, step, s.image_hw, s.text_tokens))
                       for step in ("geometry", "joint", "plan")}
        verdicts: dict[str, bool] = {}
        fields: dict[str, Any] = {}
        keep: dict[str, Any] = {}
        with tempfile.TemporaryDirectory() as tmp:
            run_check("agent", lambda: check_agent(s, Path(tmp)), s, deadline, verdicts, fields)
        run_check("flex", lambda: check_flex(s), s, deadline, verdicts, fields)
        for stage in ("geometry", "joint"):
            run_check(f"memory_{stage}", lambda st=stage: check_memory(s, st, predictions[st], keep), s, deadline,
                      verdicts, fields)
        run_check("plan", lambda: check_plan(s, keep, predictions["plan"]), s, deadline, verdicts, fields)
        run_check("flex_base", lambda: check_flex_base(s, keep), s, deadline, verdicts, fields)
    finally:
        pool.terminate()
    passed = sum(verdicts.values())
    head = f"RESULT pass={passed} fail={len(verdicts) - passed} dry_run={int(s.dry_run)} device="
    print(head + where.replace(" ", "_").replace(",", "") + " "
          + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in fields.items()))
    return 0 if passed == len(verdicts) else 1


if __name__ == "__main__":
    raise SystemExit(main())
