"""The VLGA policy: experts from the registry, assembled into a MoT, run phase by phase.

A *phase* is one joint MoT call. Leading experts whose parameters are all frozen run first, without autograd,
into an immutable K/V prefix; the remaining experts run in one call over it. The mask is block
lower-triangular, so this equals the single joint call (tested) while keeping frozen activations out of the
autograd graph. Planning runs every expert but the planner once, then only the planner per sampling step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor, nn

from vlga.experts import registry
from vlga.experts.base import Expert, Stream
from vlga.mot.assembler import KVPrefix, MoT, MoTConfig


@dataclass
class ExpertSpec:
    """One entry of ``model.policy.experts``: a registered expert type and its config block."""

    type: str
    config: dict[str, Any] = field(default_factory=dict)


@dataclass
class PolicyConfig:
    """experts: ordered name -> spec (an expert may only see experts listed before it);
    planner: the expert whose ``generate`` yields ``trajectory`` (B, 6, 2) at inference;
    drop_experts: experts left out of this build and out of every ``sees`` list (ablations, e.g. no G)."""

    experts: dict[str, ExpertSpec] = field(default_factory=dict)
    mot: MoTConfig = field(default_factory=MoTConfig)
    planner: str = "action"
    drop_experts: list[str] = field(default_factory=list)


@dataclass
class RunResult:
    outputs: dict[str, dict[str, Tensor]]
    streams: dict[str, Stream]

    def upstream(self) -> dict[str, dict[str, Tensor]]:
        """Per expert embedded so far: the features its embed shared, overlaid by its read-out once it ran."""
        return {n: {**s.shared, **self.outputs.get(n, {})} for n, s in self.streams.items()}


class VLGAPolicy(nn.Module):
    def __init__(self, config: PolicyConfig):
        super().__init__()
        self.config = config
        unknown = [n for n in config.drop_experts if n not in config.experts]
        if unknown or config.planner in config.drop_experts:
            raise ValueError(f"model.policy.drop_experts: cannot drop '{(unknown or [config.planner])[0]}' "
                             f"(configured: {', '.join(config.experts)}; the planner cannot be dropped)")
        built: dict[str, Expert] = {}
        for name, spec in config.experts.items():
            if name in config.drop_experts:
                continue
            if isinstance(spec, Mapping):
                spec = ExpertSpec(**spec)
            block = dict(spec.config)
            if "sees" in block:
                block["sees"] = [s for s in block["sees"] if s not in config.drop_experts]
            expert = registry.build(name, spec.type, block)
            expert.config.sees = [s for s in expert.config.sees if s not in config.drop_experts]
            built[name] = expert
        self.mot = MoT(built, config.mot)
        if config.planner and config.planner not in built:
            raise ValueError(f"model.policy.planner: '{config.planner}' is not among the configured experts "
                             f"({', '.join(built)})")

    @property
    def experts(self) -> Mapping[str, Expert]:
        return self.mot.experts

    # --- phases ---------------------------------------------------------------------------------------
    def _phases(self, names: list[str]) -> tuple[list[str], list[str]]:
        frozen = []
        for n in names:
            if not self.experts[n].is_frozen():
                break
            frozen.append(n)
        return frozen, names[len(frozen):]

    def _run_phase(self, names: list[str], batch: Mapping[str, Any], prefix: KVPrefix | None, keep_kv: bool,
                   result: RunResult) -> KVPrefix | None:
        """Embed ``names`` in MoT order (each seeing what the experts before it shared and, from earlier phases,
        read out), run them jointly, read them."""
        streams = {}
        for n in names:
            streams[n] = result.streams[n] = self.experts[n].embed(batch, result.upstream())
        out = self.mot(streams, prefix=prefix, keep_kv=keep_kv)
        for n in names:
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

    def losses(self, batch: Mapping[str, Any], weights: Mapping[str, float]) -> tuple[Tensor, dict[str, Tensor]]:
        """Weighted sum of the active ``<expert>.<loss>`` terms; experts no active loss needs do not run."""
        active = {k: w for k, w in weights.items() if w}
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
        total = sum(active[k] * parts[k] for k in active if k in parts)
        if not isinstance(total, Tensor):
            raise ValueError(f"none of the active losses {sorted(active)} was produced for this batch")
        return total, parts

    # --- planning ---------------------------------------------------------------------------------------
    def _encode(self, names: list[str], batch: Mapping[str, Any]) -> tuple[KVPrefix | None, RunResult]:
        result = RunResult({}, {})
        prefix = self._run_phase(names, batch, None, keep_kv=True, result=result) if names else None
        return prefix, result

    @torch.no_grad()
    def plan(self, batch: Mapping[str, Any], cached: bool = True,
             ego_status_source: str | None = None) -> dict[str, Tensor]:
        """Run the planner's ``generate``. With ``cached`` every other expert runs once into an immutable K/V
        prefix and each sampling step runs the planner alone over it; without, each step recomputes them.
        ``ego_status_source`` ("gt" | "predicted") switches the planner's conditioning for this call only."""
        planner = self.experts[self.config.planner]
        if ego_status_source is None:
            return self._plan(batch, cached)
        previous = planner.ego_status_source
        planner.ego_status_source = ego_status_source
        try:
            return self._plan(batch, cached)
        finally:
            planner.ego_status_source = previous

    def _plan(self, batch: Mapping[str, Any], cached: bool) -> dict[str, Tensor]:
        name = self.config.planner
        planner = self.experts[name]
        others = [n for n in self.mot.closure({name}) if n != name]
        prefix, result = self._encode(others, batch)

        def step(overrides: Mapping[str, Any]) -> Mapping[str, Tensor]:
            merged = {**batch, **overrides}
            pre, res = (prefix, result) if cached else self._encode(others, merged)
            stream = planner.embed(merged, res.upstream())
            return planner.read(self.mot({name: stream}, prefix=pre).hidden[name], stream, merged)

        generated = planner.generate(step, batch, result.upstream())
        if generated is None:
            raise ValueError(f"planner '{name}' does not implement generate()")
        return {**{f"{n}.{k}": v for n, o in result.outputs.items() for k, v in o.items()}, **generated}


def load_policy_config(path: str) -> PolicyConfig:
    """A ``configs/model/*.yaml`` file (the ``model.policy`` block) as a typed :class:`PolicyConfig`."""
    import yaml

    from vlga.config import from_dict

    with open(path) as f:
        data = yaml.safe_load(f)
    return from_dict(PolicyConfig, data, f"{path}")


#: Closed-loop agent ego-status settings -> the planner's conditioning source. "sensors" conditions on the
#: measured status; "none" on the agent's zeroed status; "predicted" on P's self-prediction.
AGENT_EGO_SOURCES = {"sensors": "gt", "gt": "gt", "none": "gt", "predicted": "predicted"}


class CheckpointPlanner:
    """A trained policy behind the closed-loop agent's ``plan(batch, ego_status_source)`` protocol."""

    def __init__(self, policy: VLGAPolicy):
        self.policy = policy.eval()

    @torch.no_grad()
    def plan(self, batch: dict[str, Tensor], ego_status_source: str) -> Tensor:
        """uint8 (or [0, 1] float) images, B = 1 batches -> (B, 6, 2) waypoints, metres, LIDAR frame."""
        if ego_status_source not in AGENT_EGO_SOURCES:
            raise ValueError(f"ego_status_source: '{ego_status_source}' is not one of "
                             f"{', '.join(AGENT_EGO_SOURCES)}")
        images = batch["images"]
        if images.dtype == torch.uint8:
            batch = {**batch, "images": images.float().div(255.0)}
        source = AGENT_EGO_SOURCES[ego_status_source]
        return self.policy.plan(batch, ego_status_source=source)["trajectory"].float()


def load_planner(config_path: str | None, checkpoint: str) -> CheckpointPlanner:
    """A planner from a Lightning ``.ckpt`` (its own policy config; ``config_path`` may be None) or from an
    exported ``.safetensors`` plus the ``configs/model/*.yaml`` it was trained with."""
    from vlga.checkpoints import Checkpoint, CheckpointError, load_weights

    ckpt = Checkpoint.read(checkpoint)
    if config_path:
        config = load_policy_config(config_path)
    elif ckpt.path.suffix == ".ckpt":
        from vlga.config import from_dict

        if "policy" not in ckpt.hyper_parameters:
            raise CheckpointError(f"{ckpt.path}: no vlga policy hyper-parameters; pass the model config too")
        config = from_dict(PolicyConfig, ckpt.hyper_parameters["policy"], f"{ckpt.path}:hyper_parameters.policy")
    else:
        raise CheckpointError(f"{ckpt.path}: a .safetensors export needs the model config (planner_config)")
    policy = VLGAPolicy(config)
    load_weights(policy, ckpt)
    return CheckpointPlanner(policy)
