"""Where UniDriveVLA keeps each tensor vlga needs, read from its model definition.

UniDriveVLA's detector holds ``planning_head`` (``QwenVL3APlanningHead``): ``qwen3_vl_with_expert`` (the VLM
``qwen3_vl`` — a Qwen3-VL whose language model is wrapped by peft when LoRA is configured — and the perception /
action experts, Qwen3 text models without embeddings), the front end (``feature_map_proj``,
``fusion_weight_generators``, ``unified_decoder``, ``*_proj_up`` / ``*_proj`` / ``*_proj_down``, ``occ_queries``)
and the action conditioning (``status_mlp``, ``hist_traj_encoder``, ``action_*``). The unified decoder's
``layers`` is one module per operation of its ``operation_order`` (``None`` for concat / split / deformable /
refine); the per-modality aggregation and refinement lists are indexed by decoder layer.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

PREFIX = "planning_head."
VLA = PREFIX + "qwen3_vl_with_expert."
LM = VLA + "qwen3_vl.model.language_model."
LORA_INFIX = "base_model.model."
DECODER = PREFIX + "unified_decoder."
#: peft's LoRA target modules in UniDriveVLA's ``lora_cfg``.
LORA_TARGETS = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")


class LayoutError(ValueError):
    """The checkpoint's structure is not UniDriveVLA's; the message names the key."""


@dataclass(frozen=True)
class DecoderLayerOps:
    """``unified_decoder.layers`` indices of one decoder layer's operations (temp_gnn None when absent)."""

    gnn: int
    inter_gnn: int
    norm_attn: int
    ffn: int
    norm_ffn: int
    temp_gnn: int | None


@dataclass(frozen=True)
class Layout:
    """Facts read from the keys: LoRA-wrapped VLM, and the decoder's operations grouped by layer."""

    lora: bool
    layers: tuple[DecoderLayerOps, ...]


def _op_kind(suffixes: set[str]) -> str:
    if any(s.startswith("attns.2.") for s in suffixes):
        return "temp_gnn"  # three attentions: det, map, ego over the cached instances
    if any(s.startswith("attns.1.") for s in suffixes):
        return "gnn"
    if any(s.startswith("attns.0.") for s in suffixes):
        return "inter_gnn"
    if any(s.startswith("pre_norm.") for s in suffixes):
        return "ffn"
    if suffixes == {"weight", "bias"}:
        return "norm"
    raise LayoutError(f"unified_decoder.layers: an operation with tensors {sorted(suffixes)} is none of "
                      "gnn, temp_gnn, inter_gnn, norm, ffn")


def read_layout(keys: Iterable[str]) -> Layout:
    keys = list(keys)
    ops: dict[int, set[str]] = {}
    for key in keys:
        m = re.match(re.escape(DECODER) + r"layers\.(\d+)\.(.+)", key)
        if m:
            ops.setdefault(int(m.group(1)), set()).add(m.group(2))
    kinds = [(i, _op_kind(ops[i])) for i in sorted(ops)]
    layers, current, pending_temp = [], {}, None
    for index, kind in kinds:
        if kind == "temp_gnn":
            pending_temp = index
        elif kind == "norm":
            current["norm_ffn" if "ffn" in current else "norm_attn"] = index
        else:
            current[kind] = index
        if "norm_ffn" in current:
            missing = {"gnn", "inter_gnn", "norm_attn", "ffn"} - set(current)
            if missing:
                raise LayoutError(f"unified_decoder.layers.{index}: decoder layer {len(layers)} lacks its "
                                  f"{sorted(missing)[0]} operation")
            layers.append(DecoderLayerOps(temp_gnn=pending_temp, **current))
            current, pending_temp = {}, None
    if current or pending_temp is not None:
        raise LayoutError(f"unified_decoder.layers: operations after decoder layer {len(layers)} do not form a "
                          "whole layer")
    lora = any(k.startswith(LM + LORA_INFIX) for k in keys)
    return Layout(lora, tuple(layers))


def _rewrite(key: str, rules: Iterable[tuple[str, str]]) -> str | None:
    for ours, theirs in rules:
        if key.startswith(ours):
            return theirs + key[len(ours):]
    return None


def perception_source(key: str, layout: Layout) -> str | None:
    """UniDriveVLA key of perception-expert tensor ``key`` (vlga layout), or None when it has none."""
    m = re.match(r"front_end\.decoder\.layers\.(\d+)\.([a-z_]+)\.(.+)", key)
    if m:
        k, part, rest = int(m.group(1)), m.group(2), m.group(3)
        if k >= len(layout.layers):
            return None
        ops = layout.layers[k]
        per_layer = {"det_aggregation": f"det_deformable.{k}", "map_aggregation": f"map_deformable.{k}",
                     "ego_aggregation": f"ego_deformable.{k}", "det_refine": f"det_refine.{k}",
                     "map_refine": f"map_refine.{k}", "ego_refine": f"ego_refine.{k}",
                     "det_self_attn": f"layers.{ops.gnn}.attns.0", "map_self_attn": f"layers.{ops.gnn}.attns.1",
                     "ego_cross_attn": f"layers.{ops.inter_gnn}.attns.0", "norm_attn": f"layers.{ops.norm_attn}",
                     "ffn": f"layers.{ops.ffn}", "norm_ffn": f"layers.{ops.norm_ffn}"}
        return f"{DECODER}{per_layer[part]}.{rest}" if part in per_layer else None
    m = re.match(r"front_end\.fusion\.fusion_weights\.(\d+)\.(.+)", key)
    if m:
        return f"{PREFIX}fusion_weight_generators.{m.group(1)}.2.{m.group(2)}"
    return _rewrite(key, (
        ("layers.", VLA + "qwen3_perception_expert.layers."),
        ("norm.", VLA + "qwen3_perception_expert.norm."),
        ("front_end.fusion.feature_proj.", PREFIX + "feature_map_proj."),
        ("front_end.det_anchor", DECODER + "det_instance_bank.anchor"),
        ("front_end.det_feature", DECODER + "det_instance_bank.instance_feature"),
        ("front_end.map_anchor", DECODER + "map_instance_bank.anchor"),
        ("front_end.map_feature", DECODER + "map_instance_bank.instance_feature"),
        ("front_end.ego_anchor", DECODER + "ego_instance_bank.anchor"),
        ("front_end.ego_encoder.layers.", DECODER + "ego_instance_bank.ego_feature_encoder."),
        ("front_end.decoder.box_encoder.", DECODER + "det_anchor_encoder."),
        ("front_end.decoder.point_encoder.", DECODER + "map_anchor_encoder."),
        ("front_end.decoder.motion_encoder.", DECODER + "motion_anchor_encoder."),
        ("front_end.decoder.", DECODER),  # fc_before, fc_after, motion_anchor, motion_refine
        ("front_end.det_up.", PREFIX + "det_proj_up."), ("front_end.map_up.", PREFIX + "map_proj_up."),
        ("front_end.ego_up.", PREFIX + "ego_proj_up."), ("front_end.motion_up.", PREFIX + "motion_proj_up."),
        ("front_end.det_down.", PREFIX + "det_proj."), ("front_end.map_down.", PREFIX + "map_proj."),
        ("front_end.ego_down.", PREFIX + "ego_proj_down."), ("front_end.motion_down.", PREFIX + "motion_proj_down."),
        ("front_end.occ_queries", PREFIX + "occ_queries"),
    ))


def action_source(key: str) -> str | None:
    """UniDriveVLA key of action-expert tensor ``key`` (vlga layout), or None when it has none."""
    return _rewrite(key, (
        ("layers.", VLA + "qwen3_action_expert.layers."),
        ("norm.", VLA + "qwen3_action_expert.norm."),
        ("tokens.", PREFIX),  # status_mlp, hist_traj_encoder, action_in_proj, action_time_mlp_*
        ("action_out_proj.", PREFIX + "action_out_proj."),
    ))


def understanding_source(hf_key: str, layout: Layout) -> str | None:
    """UniDriveVLA key of Qwen3-VL tensor ``hf_key`` (Hugging Face naming); for a LoRA-wrapped target
    linear this is its ``base_layer`` weight, whose ``lora_A`` / ``lora_B`` sit beside it."""
    if hf_key.startswith("model.language_model."):
        rest = hf_key[len("model.language_model."):]
        if not layout.lora:
            return LM + rest
        m = re.match(r"(layers\.\d+\.(?:self_attn|mlp)\.(\w+))\.weight$", rest)
        if m and m.group(2) in LORA_TARGETS:
            return f"{LM}{LORA_INFIX}{m.group(1)}.base_layer.weight"
        return LM + LORA_INFIX + rest
    return _rewrite(hf_key, (("model.visual.", VLA + "qwen3_vl.model.visual."),
                             ("lm_head.", VLA + "qwen3_vl.lm_head.")))


def lora_pair(base_key: str) -> tuple[str, str]:
    """``….base_layer.weight`` -> (its ``lora_A.default.weight``, ``lora_B.default.weight``) keys."""
    stem = base_key[: -len("base_layer.weight")]
    return stem + "lora_A.default.weight", stem + "lora_B.default.weight"
