"""The VLGA policy: experts from the registry, assembled into a MoT, run phase by phase.

A *phase* is one joint MoT call. Leading experts whose parameters are all frozen run first, without autograd,
into an immutable K/V prefix; the remaining experts run in one call over it. The mask is block
lower-triangular, so this equals the single joint call (tested) while keeping frozen activations out of the
autograd graph. Planning runs every expert but the planner once, then only the planner per sampling step.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
import contextlib
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
import time
from typing import Any

import torch
from torch import Tensor, nn

from vlga.config import ConfigError, from_dict, read_yaml
from vlga.experts import registry
from vlga.experts.base import Expert, StepFn, Stream
from vlga.mot.assembler import CallPlan, KVPrefix, MoT, MoTConfig

#: Where a policy's state dict keeps the experts (the MoT holds them); EMA and exports name keys below it.
EXPERTS_PREFIX = "mot.experts."


@dataclass
class ExpertSpec:
    """One entry of ``model.policy.experts``: a registered expert type and its config block."""

    type: str
    config: dict[str, Any] = field(default_factory=dict)


@dataclass
class PolicyConfig:
    """experts: ordered name -> spec (an expert may only see experts listed before it);
    planner: the expert whose ``generate`` yields ``trajectory`` (B, 6, 2) at inference."""

    experts: dict[str, ExpertSpec] = field(default_factory=dict)
    mot: MoTConfig = field(default_factory=MoTConfig)
    planner: str = "action"


@dataclass(frozen=True)
class BatchProcessor:
    """The experts' data-side steps in policy order (e.g. U's prompt tokens): batch dict -> batch dict.

    Plain and picklable, so DataLoader workers run it; the DataModule, the closed-loop planner and tests
    build every model batch through it, and the forward itself reads only fixed-shape tensors.
    """

    steps: tuple[Callable[[dict], dict], ...] = ()

    def __call__(self, batch: Mapping[str, Any]) -> dict[str, Any]:
        batch = dict(batch)
        for step in self.steps:
            batch = step(batch)
        return batch


@dataclass
class RunResult:
    outputs: dict[str, dict[str, Tensor]]
    streams: dict[str, Stream]

    def upstream(self) -> dict[str, dict[str, Tensor]]:
        """Per expert embedded so far: the features its embed shared, overlaid by its read-out once it ran."""
        return {n: {**s.shared, **self.outputs.get(n, {})} for n, s in self.streams.items()}


class VLGAPolicy(nn.Module):
    """``drop``: experts left out of this build and out of every ``sees`` list (ablations, e.g. no G; the
    YAML's ``model.drop_experts``). ``where`` / ``drop_where``: those configs' paths in messages."""

    def __init__(self, config: PolicyConfig, where: str = "model.policy", drop: Sequence[str] = (),
                 drop_where: str = "model.drop_experts"):
        super().__init__()
        self.config = config
        unknown = [n for n in drop if n not in config.experts]
        if unknown or config.planner in drop:
            raise ConfigError(f"{drop_where}: cannot drop '{(unknown or [config.planner])[0]}' "
                              f"(configured: {', '.join(config.experts)}; the planner cannot be dropped)")
        built: dict[str, Expert] = {}
        for name, spec in config.experts.items():
            if name in drop:
                continue
            if isinstance(spec, Mapping):
                spec = ExpertSpec(**spec)
            block = dict(spec.config)
            if "sees" in block:
                block["sees"] = [s for s in block["sees"] if s not in drop]
            expert = registry.build(name, spec.type, block, f"{where}.experts")
            expert.config.sees = [s for s in expert.config.sees if s not in drop]
            built[name] = expert
        try:
            self.mot = MoT(built, config.mot)
        except ValueError as exc:  # the MoT names keys relative to this block
            raise ConfigError(f"{where}.{exc}") from exc
        if config.planner and config.planner not in built:
            raise ConfigError(f"{where}.planner: '{config.planner}' is not among the configured experts "
                              f"({', '.join(built)})")
        self._compiled_step: Callable[..., Mapping[str, Tensor]] | None = None  # compile_planning's
        #: compile_planning's prefix parts: (object, attribute, compiled callable), see _compiled_prefix.
        self._compiled_parts: tuple[tuple[Any, str, Callable[..., Any]], ...] = ()

    @property
    def experts(self) -> Mapping[str, Expert]:
        return self.mot.experts

    def processor(self) -> BatchProcessor:
        """What turns a raw batch (docs/batch_format.md) into this policy's input."""
        return BatchProcessor(tuple(e.processor for e in self.experts.values() if e.processor is not None))

    # --- phases ---------------------------------------------------------------------------------------
    def _phases(self, names: list[str]) -> tuple[list[str], list[str]]:
        frozen = []
        for n in names:
            if not self.experts[n].is_frozen():
                break
            frozen.append(n)
        return frozen, names[len(frozen):]

    def _run_phase(self, names: list[str], batch: Mapping[str, Any], prefix: KVPrefix | None, keep_kv: bool,
                   result: RunResult, reads: Collection[str] | None = None, split_rows: bool = False,
                   ) -> KVPrefix | None:
        """Embed ``names`` in MoT order (each seeing what the experts before it shared and, from earlier phases,
        read out), run them jointly (``split_rows``: :meth:`MoT.prepare`'s), read them (only those in
        ``reads`` unless it is None)."""
        streams = {}
        for n in names:
            streams[n] = result.streams[n] = self.experts[n].embed(batch, result.upstream())
        plan = self.mot.prepare(streams, prefix, split_rows)  # host-side with split_rows: outside a compiled MoT
        out = self.mot(streams, prefix=prefix, keep_kv=keep_kv, plan=plan)
        for n in names:
            if reads is None or n in reads:
                result.outputs[n] = self.experts[n].read(out.hidden[n], streams[n], batch)
        return out.prefix

    def run(self, batch: Mapping[str, Any], needed: set[str], split_frozen: bool = True) -> RunResult:
        """Compute the experts ``needed`` (and what they see). With ``split_frozen`` the frozen leading
        experts run without autograd as a prefix; without it everything is one joint call."""
        names = self.mot.closure(needed)
        result = RunResult({}, {})
        prefix = None
        frozen, rest = self._phases(names) if split_frozen else ([], names)
        if frozen:
            with torch.no_grad():
                prefix = self._run_phase(frozen, batch, None, keep_kv=bool(rest), result=result)
        if rest:
            self._run_phase(rest, batch, prefix, keep_kv=False, result=result)
        return result

    def train(self, mode: bool = True) -> VLGAPolicy:
        """Experts none of whose parameters train stay in eval mode, as at inference: frozen U and P keep their
        dropout off and their norms' running statistics fixed while G and A train on their outputs."""
        super().train(mode)
        for expert in self.experts.values():
            if expert.is_frozen():
                expert.eval()
        return self

    def forward(self, batch: Mapping[str, Any], weights: Mapping[str, float]) -> tuple[Tensor, dict[str, Tensor]]:
        """The training entry, :meth:`losses`; a module call, so a sharded policy's root unit gathers here."""
        return self.losses(batch, weights)

    def losses(self, batch: Mapping[str, Any], weights: Mapping[str, float]) -> tuple[Tensor, dict[str, Tensor]]:
        """Weighted sum of the active ``<expert>.<loss>`` terms; experts no active loss needs do not run. An
        active loss its expert did not produce (labels absent from the batch, a head its config leaves out,
        e.g. ``perception.occupancy`` with ``occupancy_head: false``) is an error naming it, never dropped."""
        active = {k: w for k, w in weights.items() if w}
        if not active:
            raise ConfigError("loss_weights: no loss has a non-zero weight")
        needed = set()
        for key in active:
            name, _, loss = key.partition(".")
            if name not in self.experts or loss not in self.experts[name].loss_names:
                known = [f"{n}.{l}" for n, e in self.experts.items() for l in e.loss_names]
                raise KeyError(f"loss_weights: unknown loss '{key}' (known: {', '.join(known)})")
            needed.add(name)
        result = self.run(batch, needed)
        parts: dict[str, Tensor] = {}
        for name in sorted(needed):
            terms = self.experts[name].loss(result.outputs[name], result.streams[name], batch)
            for loss, value in terms.items():
                parts[f"{name}.{loss}"] = value
        for key, weight in active.items():
            if key not in parts:
                name = key.partition(".")[0]
                produced = [k.partition(".")[2] for k in parts if k.startswith(f"{name}.")]
                raise ConfigError(f"loss_weights: active loss '{key}' (weight {weight:g}) was not produced for this "
                                  f"batch (expert '{name}' gave: {', '.join(produced) or 'nothing'}); its labels "
                                  "or its head are missing: supply them or set its weight to 0")
        total = sum(active[k] * parts[k] for k in active)
        return total, parts

    # --- planning ---------------------------------------------------------------------------------------
    def _encode(self, names: list[str], batch: Mapping[str, Any], reads: Collection[str] | None = None,
                split_rows: bool = False) -> tuple[KVPrefix | None, RunResult]:
        result = RunResult({}, {})
        if not names:
            return None, result
        return self._run_phase(names, batch, None, True, result, reads, split_rows), result

    @torch.no_grad()
    def plan(self, batch: Mapping[str, Any], cached: bool = True, ego_status_source: str | None = None,
             compile: bool = False, times: dict[str, float] | None = None, prefix_outputs: bool = True,
             split_attention: bool = False) -> dict[str, Tensor]:
        """Run the planner's ``generate``. With ``cached`` every other expert runs once into an immutable K/V
        prefix and each sampling step runs the planner alone over it; without, each step recomputes them.
        A cached plan whose planner splits its embed (:meth:`Expert.condition`) also builds the steps' mask,
        positions and conditioning once; each step then only embeds the actions and runs the planner's layers.
        ``ego_status_source`` ("gt" | "predicted") switches the planner's conditioning for this call only.
        ``compile``: the prefix's parts and the steps run :meth:`compile_planning`'s compiled ones (built with
        its defaults on first use, after that plan's prefix, which then runs eager; the cached, split path
        only). ``times``: seconds are added to its ``encode`` (the prefix and the
        planner's conditioning), ``mask`` (the steps' mask and positions) and ``steps`` (the sampling loop less
        ``mask``) entries, the device synchronised at each boundary; leave it None when not measuring.
        Returns the planner's outputs (``trajectory``) and, with ``prefix_outputs``, every other expert's
        read-out as ``<expert>.<key>``; without, only the read-outs the planner uses run
        (:meth:`Expert.upstream_reads`: e.g. P's decoder only for the predicted ego status).
        ``split_attention``: the prefix's attention runs per expert over only the keys it sees, unmasked where
        it sees all of them or the causal triangle (:meth:`AttentionPlan.split_rows`: equal up to float
        summation order; it reads the mask on the host, so such a plan neither traces nor compiles as one
        graph, though ``compile`` still compiles its parts; the closed-loop agent's plan sets it)."""
        planner = self.experts[self.config.planner]
        if ego_status_source is None:
            return self._plan(batch, cached, compile, times, prefix_outputs, split_attention)
        previous = planner.ego_status_source
        planner.ego_status_source = ego_status_source
        try:
            return self._plan(batch, cached, compile, times, prefix_outputs, split_attention)
        finally:
            planner.ego_status_source = previous

    def compile_planning(self, backend: str | Callable = "inductor", mode: str | None = "reduce-overhead") -> None:
        """Compile for ``plan(compile=True)``, reused across plans (a new batch size or device recompiles).
        The split sampling step: ``torch.compile(fullgraph=True)``, ``mode`` (inductor only; reduce-overhead
        captures CUDA graphs on a GPU). The prefix, default mode: each expert's :attr:`Expert.static_parts`
        (U's vision tower, P's front end, G's backbone: one shape at every tick, ``dynamic=False``) and the
        MoT's layers, whose call plan is built outside (:meth:`MoT.prepare`, host-side when split). The prompt's
        length follows the past waypoints' text, so it changes from tick to tick: the MoT layers and the step
        see it and compile twice, for the first length and then with the length dynamic (``dynamic=None``),
        instead of once per length (Dynamo's recompile limit would end a route)."""
        options = {"mode": mode} if backend == "inductor" else {}
        self._compiled_step = torch.compile(self._sample_step, fullgraph=True, dynamic=None, backend=backend,
                                            **options)
        parts = [(self.mot, "forward", dict(dynamic=None))]
        for expert in self.experts.values():
            for dotted in expert.static_parts:
                path, _, attr = dotted.rpartition(".")
                owner = expert.get_submodule(path)
                if isinstance(getattr(owner, attr), nn.Module):  # a submodule: its forward
                    owner, attr = getattr(owner, attr), "forward"
                parts.append((owner, attr, dict(dynamic=False)))
        self._compiled_parts = tuple((owner, attr, torch.compile(getattr(owner, attr), backend=backend, **kwargs))
                                     for owner, attr, kwargs in parts)

    @contextlib.contextmanager
    def _compiled_prefix(self, compiled: bool) -> Iterator[None]:
        """Within, with ``compiled``, :meth:`compile_planning`'s prefix parts run compiled: each compiled callable
        shadows its method on that object as an instance attribute, removed on exit, so eager plans and
        training never run it."""
        parts = self._compiled_parts if compiled else ()
        for owner, attr, fn in parts:
            setattr(owner, attr, fn)
        try:
            yield
        finally:
            for owner, attr, _ in parts:
                delattr(owner, attr)

    def _plan(self, batch: Mapping[str, Any], cached: bool, compile: bool, times: dict[str, float] | None,
              prefix_outputs: bool, split_attention: bool) -> dict[str, Tensor]:
        name = self.config.planner
        planner = self.experts[name]
        clock = _Clock(times, next(planner.parameters()).device)
        others = [n for n in self.mot.closure({name}) if n != name]
        reads = None if prefix_outputs else set(planner.upstream_reads())
        with self._compiled_prefix(compile):
            prefix, result = self._encode(others, batch, reads, split_attention)
        conditioning = planner.condition(batch, result.upstream()) if cached else None
        clock.lap("encode")
        if conditioning is not None:
            if compile and self._compiled_step is None:
                self.compile_planning()
            step = self._split_step(conditioning, prefix, batch, compile, clock)
        elif compile:
            raise ValueError(f"plan(compile=True) needs cached=True and a planner that splits its embed "
                             f"('{name}' is {type(planner).__name__}; see Expert.condition)")
        else:
            def step(overrides: Mapping[str, Any]) -> Mapping[str, Tensor]:
                merged = {**batch, **overrides}
                pre, res = (prefix, result) if cached else self._encode(others, merged, reads, split_attention)
                stream = planner.embed(merged, res.upstream())
                return planner.read(self.mot({name: stream}, prefix=pre).hidden[name], stream, merged)

        generated = planner.generate(step, batch, result.upstream())
        if generated is None:
            raise ValueError(f"planner '{name}' does not implement generate()")
        clock.lap("steps")
        if not prefix_outputs:
            return generated
        return {**{f"{n}.{k}": v for n, o in result.outputs.items() for k, v in o.items()}, **generated}

    def _split_step(self, conditioning: Mapping[str, Tensor], prefix: KVPrefix | None, batch: Mapping[str, Any],
                    compiled: bool, clock: _Clock) -> StepFn:
        """The sampling step over a split embed: the MoT's call plan comes from the first step's stream (every
        step shares its metadata) and serves them all; each step runs :meth:`_sample_step`, eager or compiled."""
        calls: list[CallPlan] = []
        run = self._compiled_step if compiled else self._sample_step

        def step(overrides: Mapping[str, Any]) -> Mapping[str, Tensor]:
            merged = {**batch, **overrides}
            if not calls:
                clock.lap("steps")
                name = self.config.planner
                calls.append(self.mot.prepare({name: self.experts[name].embed_step(conditioning, merged)}, prefix))
                clock.lap("mask")
            if compiled:
                # CUDA graphs (reduce-overhead) may reuse their output buffers now: the last step's velocity
                # was consumed by the sampler; a no-op elsewhere.
                torch.compiler.cudagraph_mark_step_begin()
            return run(conditioning, calls[0], prefix, merged)

        return step

    def _sample_step(self, conditioning: Mapping[str, Tensor], call: CallPlan, prefix: KVPrefix | None,
                     batch: Mapping[str, Any]) -> Mapping[str, Tensor]:
        """One sampling step, tensors in and out: embed the actions, run the planner over the prefix, read."""
        name = self.config.planner
        planner = self.experts[name]
        stream = planner.embed_step(conditioning, batch)
        return planner.read(self.mot({name: stream}, prefix=prefix, plan=call).hidden[name], stream, batch)


class _Clock:
    """Adds the seconds since the last lap to ``times[key]``, the device synchronised first (GPU work lands in
    the part that queued it); free when ``times`` is None."""

    def __init__(self, times: dict[str, float] | None, device: torch.device):
        self.times, self.device = times, device
        self.last = time.perf_counter() if times is not None else 0.0

    def lap(self, key: str) -> None:
        if self.times is None:
            return
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        now = time.perf_counter()
        self.times[key] = self.times.get(key, 0.0) + now - self.last
        self.last = now


def without_weights(config: PolicyConfig) -> PolicyConfig:
    """The same architecture with every weights file (``checkpoint``, ``weights``, at any depth of an
    expert's block) set to null: random init, for shape-only builds (FakeTensorMode, the meta device)."""

    def strip(block: Any) -> Any:
        if isinstance(block, Mapping):
            return {k: None if k in ("checkpoint", "weights") else strip(v) for k, v in block.items()}
        return block

    experts = {}
    for name, spec in config.experts.items():
        spec = spec if isinstance(spec, ExpertSpec) else ExpertSpec(**spec)
        experts[name] = ExpertSpec(spec.type, strip(spec.config))
    return dataclasses.replace(config, experts=experts)


def load_policy_config(path: str | Path) -> PolicyConfig:
    """A ``configs/model/*.yaml`` file (the ``model.policy`` block) as a typed :class:`PolicyConfig`."""
    return from_dict(PolicyConfig, read_yaml(path), str(path))
