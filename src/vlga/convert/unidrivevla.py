"""``vlga convert-unidrivevla``: a released UniDriveVLA checkpoint -> U, P and A weights vlga loads.

The release is a DeepSpeed / mmcv torch file (weights under ``module`` or ``state_dict``, keys possibly
prefixed ``module.``), read with ``weights_only=True``. Every tensor is either mapped (LoRA adapters merged into
the VLM: W + (alpha / r)·B·A) or dropped for a reason written in the report; anything else, and any tensor the
model config needs but the file lacks or holds in another shape, is an error naming it. The expected tensors
come from the model config's experts, built on the meta device (no memory). Output, written to a temporary
sibling and renamed, never over an existing directory:

    OUT/understanding/   Hugging Face Qwen3-VL directory: model.safetensors, config.json (vocab resized as
                         UniDriveVLA resized it), the tokenizer and preprocessor files of --qwen
    OUT/perception.safetensors, OUT/action.safetensors   the experts' state dicts, vlga layout
    OUT/conversion_report.json                           every source tensor: mapped / merged / dropped, why
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors.torch import save_file
from torch import Tensor

from vlga import weights
from vlga.upstream.qwen3_vl.checkpoint import checkpoint_key, read_hf_config
from vlga.upstream.unidrivevla.checkpoint import (
    DECODER,
    LM,
    LORA_INFIX,
    PREFIX,
    VLA,
    Layout,
    LayoutError,
    action_source,
    lora_pair,
    perception_source,
    read_layout,
    understanding_source,
)
from vlga.cli_args import ArgumentParser
from vlga.experts import registry
from vlga.experts.action import ActionConfig
from vlga.policy import ExpertSpec, load_policy_config
from vlga.weights import CheckpointError

#: The expert types a UniDriveVLA checkpoint converts into; each writes the file of its name.
ROLES = ("understanding", "perception", "action")
#: UniDriveVLA's ``lora_cfg``: r = 64, lora_alpha = 128 in every released stage config.
DEFAULT_LORA_ALPHA = 128.0
DEFAULT_MODEL = "configs/model/vlga_base.yaml"


@dataclass
class Report:
    """Per source tensor: mapped (-> "role:key"), merged (a LoRA factor -> the weight it went into) or dropped
    (-> why)."""

    source: str
    mapped: dict[str, str] = field(default_factory=dict)
    merged: dict[str, str] = field(default_factory=dict)
    dropped: dict[str, str] = field(default_factory=dict)

    def summary(self) -> str:
        reasons: dict[str, int] = {}
        for why in self.dropped.values():
            reasons[why] = reasons.get(why, 0) + 1
        lines = [f"{self.source}: {len(self.mapped)} tensors mapped, {len(self.merged)} LoRA factors merged, "
                 f"{len(self.dropped)} dropped on purpose"]
        lines += [f"  dropped {n:5d}: {why}" for why, n in sorted(reasons.items(), key=lambda r: -r[1])]
        return "\n".join(lines)


def read_state(path: str | Path) -> dict[str, Tensor]:
    """The model tensors of a UniDriveVLA file: unwrap ``module`` / ``state_dict``, strip ``module.`` prefixes."""
    raw = weights.read_file(path)
    for key in ("module", "state_dict"):
        if isinstance(raw, Mapping) and isinstance(raw.get(key), Mapping):
            raw = raw[key]
            break
    if not isinstance(raw, Mapping) or not raw:
        raise CheckpointError(f"{path}: holds no state dict (expected one under 'module' or 'state_dict')")
    state = {}
    for key, value in weights.as_tensors(raw, str(path)).items():
        while key.startswith("module."):
            key = key[len("module."):]
        state[key] = value
    return state


def expected_tensors(model_config: str | Path) -> dict[str, dict[str, tuple[int, ...]]]:
    """role -> {key: shape} the model config's U / P / A load (U in Hugging Face naming), built on meta."""
    config = load_policy_config(str(model_config))
    found: dict[str, dict[str, tuple[int, ...]]] = {}
    for name, spec in config.experts.items():
        spec = spec if isinstance(spec, ExpertSpec) else ExpertSpec(**spec)
        role = spec.type
        if role not in ROLES:
            continue
        if role in found:
            raise CheckpointError(f"{model_config}: two experts of type '{spec.type}'")
        block = {**spec.config, "checkpoint": None}
        block.pop("tokenizer", None)
        with torch.device("meta"):
            expert = registry.build(name, spec.type, block)
        shapes = {k: tuple(v.shape) for k, v in expert.state_dict().items()}
        found[role] = {checkpoint_key(k): s for k, s in shapes.items()} if role == "understanding" else shapes
    missing = [r for r in ROLES if r not in found]
    if missing:
        raise CheckpointError(f"{model_config}: no expert of type '{missing[0]}' to convert into")
    return found


def _same(a: Tensor, b: Tensor) -> bool:
    """Equal tensors; a layout without values (meta tensors) can only agree in shape."""
    return a.shape == b.shape and (a.is_meta or b.is_meta or torch.equal(a, b))


@dataclass
class _Plan:
    state: dict[str, Tensor]
    layout: Layout
    lora_alpha: float
    ema: bool
    report: Report
    claimed: set[str] = field(default_factory=set)

    def take(self, key: str, role: str, target: str) -> Tensor:
        if key not in self.state:
            raise CheckpointError(f"{self.report.source}: missing key '{key}' (for {role} '{target}')")
        self.claimed.add(key)
        self.report.mapped[key] = f"{role}:{target}"
        ema_key = "ema_" + key.replace(".", "_")
        return self.state[ema_key] if self.ema and ema_key in self.state else self.state[key]

    def merged(self, base_key: str, role: str, target: str) -> Tensor:
        weight = self.take(base_key, role, target)
        a_key, b_key = lora_pair(base_key)
        a, b = (self.take(k, role, target) for k in (a_key, b_key))
        for k in (a_key, b_key):
            self.report.merged[k] = self.report.mapped.pop(k)
        scale = self.lora_alpha / a.shape[0]
        return (weight.float() + scale * (b.float() @ a.float())).to(weight.dtype)


def plan_conversion(state: dict[str, Tensor], expected: dict[str, dict[str, tuple[int, ...]]], source: str,
                    action_stats: tuple[list[float], list[float]], lora_alpha: float = DEFAULT_LORA_ALPHA,
                    ema: bool = False) -> tuple[dict[str, dict[str, Tensor]], Report]:
    """Map ``state`` onto ``expected`` (see :func:`expected_tensors`) -> role -> tensors, and the report."""
    try:
        layout = read_layout(state)
    except LayoutError as exc:
        raise CheckpointError(f"{source}: {exc}") from None
    plan = _Plan(state, layout, lora_alpha, ema, Report(source))
    out: dict[str, dict[str, Tensor]] = {}
    for role, shapes in expected.items():
        tensors = {}
        for target, shape in shapes.items():
            if role == "understanding":
                key = understanding_source(target, layout)
            elif role == "perception":
                key = perception_source(target, layout)
            else:
                key = action_source(target)
            if key is None:
                hint = " (set occupancy_head: false)" if target.startswith("occupancy_head.") else ""
                raise CheckpointError(f"{source}: {role} '{target}' has no counterpart in a UniDriveVLA "
                                      f"checkpoint{hint}")
            value = plan.merged(key, role, target) if key.endswith(".base_layer.weight") else plan.take(
                key, role, target)
            if target == "front_end.occ_queries":
                value = value.reshape(value.shape[-2:])  # UniDriveVLA keeps a leading batch axis of 1
            if tuple(value.shape) != shape:
                raise CheckpointError(f"{source}: '{key}' has shape {list(value.shape)}, {role} '{target}' needs "
                                      f"{list(shape)} (does the model config match this checkpoint?)")
            tensors[target] = value.contiguous()
        out[role] = tensors
    _drop_the_rest(plan, expected, action_stats)
    return out, plan.report


def _drop_the_rest(plan: _Plan, expected, action_stats) -> None:
    state, report = plan.state, plan.report
    temporal = {f"{DECODER}layers.{ops.temp_gnn}." for ops in plan.layout.layers if ops.temp_gnn is not None}
    tied = "lm_head.weight" not in expected["understanding"]
    mean, std = action_stats
    for key in sorted(k for k in state if k not in plan.claimed):
        if key.startswith("ema_"):
            why = ("mmcv EMAHook's shadow copy, used in place of the parameter (--ema)" if plan.ema else
                   "mmcv EMAHook's shadow copy of a parameter (convert with --ema to use it instead)")
        elif key.startswith(tuple(temporal)):
            why = ("temporal attention to instances cached from the previous frame; vlga runs UniDriveVLA's "
                   "first-frame path")
        elif key == f"{DECODER}det_instance_bank.anchor_handler.fix_scale":
            why = "key points that only project cached instances between frames (temporal path)"
        elif key.startswith(f"{DECODER}ego_anchor_encoder."):
            twin = key.replace("ego_anchor_encoder.", "det_anchor_encoder.")
            if twin not in state or not _same(state[key], state[twin]):
                raise CheckpointError(f"{report.source}: '{key}' differs from '{twin}'; UniDriveVLA shares that "
                                      "module, so vlga keeps one")
            why = "the same module as det_anchor_encoder (UniDriveVLA shares it); checked equal"
        elif key == f"{VLA}qwen3_vl.lm_head.weight" and tied:
            embed = f"{LM}{LORA_INFIX if plan.layout.lora else ''}embed_tokens.weight"
            if embed not in state or not _same(state[key], state[embed]):
                raise CheckpointError(f"{report.source}: '{key}' differs from '{embed}', but the model config "
                                      "ties them (tie_word_embeddings)")
            why = "tied to embed_tokens (tie_word_embeddings); checked equal"
        elif key.startswith(f"{PREFIX}occ_decoder."):
            why = ("OccWorld VAE decoder of UniDriveVLA's 3-D occupancy loss (training only); vlga reads its "
                   "occupancy tokens with its own BEV head")
        elif key.startswith(f"{PREFIX}depth_net."):
            why = "auxiliary depth supervision head (training only)"
        elif key in (f"{PREFIX}loss_planning.delta_mu", f"{PREFIX}loss_planning.delta_std"):
            want = mean if key.endswith("delta_mu") else std
            if not state[key].is_meta and not torch.allclose(state[key].float(), torch.tensor(want), atol=1e-6):
                raise CheckpointError(f"{report.source}: '{key}' = {state[key].tolist()}, but the action expert "
                                      f"normalises with {want} (set action.delta_mean / delta_std)")
            why = "the planning loss's normalisation; checked equal to action.delta_mean / delta_std"
        else:
            raise CheckpointError(f"{report.source}: unexpected key '{key}' (not UniDriveVLA's, or a part vlga "
                                  "does not know)")
        report.dropped[key] = why


def _write_understanding(directory: Path, tensors: dict[str, Tensor], qwen: Path) -> None:
    config = read_hf_config(qwen)
    directory.mkdir()
    for item in qwen.iterdir():
        if item.is_file() and not item.name.endswith(".safetensors") and item.name != "model.safetensors.index.json":
            shutil.copy2(item, directory / item.name)
    rows = tensors["model.language_model.embed_tokens.weight"].shape[0]
    text = config.setdefault("text_config", {})
    text["vocab_size"] = config["vocab_size"] = rows  # UniDriveVLA resized the embedding to its tokenizer
    (directory / "config.json").write_text(json.dumps(config, indent=2))
    save_file(tensors, str(directory / "model.safetensors"), metadata={"format": "pt", "producer": "vlga"})


def convert(checkpoint: str | Path, out: str | Path, qwen: str | Path, model_config: str | Path = DEFAULT_MODEL,
            lora_alpha: float = DEFAULT_LORA_ALPHA, ema: bool = False) -> Report:
    out, qwen = Path(out), Path(qwen)
    if out.exists():
        raise CheckpointError(f"{out}: already exists; refusing to overwrite (choose another --out)")
    expected = expected_tensors(model_config)
    action = _action_config(model_config)
    tensors, report = plan_conversion(read_state(checkpoint), expected, str(checkpoint),
                                      (action["delta_mean"], action["delta_std"]), lora_alpha, ema)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        _write_understanding(tmp / "understanding", tensors["understanding"], qwen)
        for role in ("perception", "action"):
            save_file(tensors[role], str(tmp / f"{role}.safetensors"), metadata={"format": "pt", "producer": "vlga"})
        body = {"source": report.source, "mapped": report.mapped, "merged_lora": report.merged,
                "dropped": report.dropped}
        (tmp / "conversion_report.json").write_text(json.dumps(body, indent=1))
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return report


def _action_config(model_config: str | Path) -> dict:
    for spec in load_policy_config(str(model_config)).experts.values():
        spec = spec if isinstance(spec, ExpertSpec) else ExpertSpec(**spec)
        if spec.type == "action":
            defaults = ActionConfig()
            return {k: spec.config.get(k, getattr(defaults, k)) for k in ("delta_mean", "delta_std")}
    raise CheckpointError(f"{model_config}: no expert of type 'action'")


def main(argv: list[str]) -> int:
    p = ArgumentParser(prog="vlga convert-unidrivevla", description=__doc__.splitlines()[0])
    p.add_argument("checkpoint", help="UniDriveVLA checkpoint (e.g. mp_rank_00_model_states.pt)")
    p.add_argument("--out", required=True, help="output directory (must not exist)")
    p.add_argument("--qwen", required=True,
                   help="the Qwen3-VL snapshot UniDriveVLA started from (its tokenizer and config.json)")
    p.add_argument("--model", default=DEFAULT_MODEL, help=f"vlga model config to convert for ({DEFAULT_MODEL})")
    p.add_argument("--lora-alpha", type=float, default=DEFAULT_LORA_ALPHA,
                   help="LoRA alpha of the VLM adapters (UniDriveVLA: 128; r is read from the tensors)")
    p.add_argument("--ema", action="store_true", help="use mmcv EMAHook's ema_* copies where present")
    args = p.parse_args(argv)
    report = convert(args.checkpoint, args.out, args.qwen, args.model, args.lora_alpha, args.ema)
    print(report.summary())
    print(f"wrote {args.out} (report: {Path(args.out) / 'conversion_report.json'})")
    return 0

