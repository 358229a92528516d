"""Reading a Hugging Face Qwen3-VL checkpoint directory: its config, and its safetensors shard by shard."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from safetensors import safe_open
from tokenizers import Tokenizer
from torch import nn

from vlga import weights
from vlga.weights import CheckpointError, TensorInfo

# Checkpoint key prefix -> module key prefix; the text decoder's layers are the expert's own ``layers``.
_PREFIXES = (("model.language_model.", ""), ("model.visual.", "visual."), ("lm_head.", "lm_head."))
# safetensors header dtype names.
_DTYPES = {"F64": torch.float64, "F32": torch.float32, "F16": torch.float16, "BF16": torch.bfloat16,
           "F8_E4M3": torch.float8_e4m3fn, "F8_E5M2": torch.float8_e5m2, "I64": torch.int64, "I32": torch.int32,
           "I16": torch.int16, "I8": torch.int8, "U8": torch.uint8, "BOOL": torch.bool}


def read_hf_config(directory: str | Path) -> dict[str, Any]:
    """config.json of a Qwen3-VL checkpoint directory, checked to be one."""
    path = Path(directory) / "config.json"
    if not path.is_file():
        raise CheckpointError(f"checkpoint {directory}: no config.json (expected a Hugging Face Qwen3-VL "
                              "directory)")
    config = json.loads(path.read_text())
    if config.get("model_type") != "qwen3_vl":
        raise CheckpointError(f"checkpoint {directory}: config.json has model_type "
                              f"'{config.get('model_type')}', not 'qwen3_vl'")
    return config


def expert_fields(directory: str | Path) -> dict[str, Any]:
    """UnderstandingConfig fields (architecture, rope, vision, image mean/std) described by the checkpoint."""
    config = read_hf_config(directory)
    text, vision = config.get("text_config", {}), config.get("vision_config", {})
    rope = text.get("rope_parameters") or text.get("rope_scaling") or {}
    if rope.get("rope_type", "default") != "default" or not rope.get("mrope_interleaved", True):
        raise CheckpointError(f"checkpoint {directory}: only default interleaved M-RoPE is supported, "
                              f"got {rope}")
    fields: dict[str, Any] = {
        "vocab_size": text["vocab_size"], "hidden_size": text["hidden_size"],
        "intermediate_size": text["intermediate_size"], "num_layers": text["num_hidden_layers"],
        "num_heads": text["num_attention_heads"], "num_kv_heads": text["num_key_value_heads"],
        "head_dim": text.get("head_dim", text["hidden_size"] // text["num_attention_heads"]),
        "attention_bias": text.get("attention_bias", False), "rms_norm_eps": text.get("rms_norm_eps", 1e-6),
        "rope_theta": float(rope.get("rope_theta", text.get("rope_theta", 5_000_000.0))),
        "mrope_section": list(rope.get("mrope_section", [24, 20, 20])),
        "tie_word_embeddings": config.get("tie_word_embeddings", text.get("tie_word_embeddings", False)),
    }
    keys = ("depth", "hidden_size", "intermediate_size", "num_heads", "in_channels", "patch_size",
            "temporal_patch_size", "spatial_merge_size", "out_hidden_size", "num_position_embeddings",
            "deepstack_visual_indexes", "hidden_act")
    fields["vision"] = {k: vision[k] for k in keys if k in vision}
    fields["vision"]["deepstack_visual_indexes"] = list(fields["vision"].get("deepstack_visual_indexes", []))
    pre = Path(directory) / "preprocessor_config.json"
    if pre.is_file():
        stats = json.loads(pre.read_text())
        fields["vision"].update({k: list(stats[k]) for k in ("image_mean", "image_std") if k in stats})
    return fields


def check_token_ids(directory: str | Path, tokenizer: Tokenizer) -> None:
    """The checkpoint's image / vision-start / vision-end ids are the tokenizer's (else features land
    on the wrong tokens)."""
    config = read_hf_config(directory)
    for key, token in (("image_token_id", "<|image_pad|>"), ("vision_start_token_id", "<|vision_start|>"),
                       ("vision_end_token_id", "<|vision_end|>")):
        if key in config and tokenizer.token_to_id(token) != config[key]:
            raise CheckpointError(f"checkpoint {directory}: config.json {key} = {config[key]}, but the "
                                  f"tokenizer maps {token} to {tokenizer.token_to_id(token)}")


def shard_files(directory: str | Path) -> list[Path]:
    """The safetensors files of a checkpoint: the sharded index's files, or the single model.safetensors."""
    directory = Path(directory)
    index = directory / "model.safetensors.index.json"
    if index.is_file():
        names = sorted(set(json.loads(index.read_text())["weight_map"].values()))
        missing = [n for n in names if not (directory / n).is_file()]
        if missing:
            raise CheckpointError(f"checkpoint {directory}: shard {missing[0]} listed in the index is "
                                  "missing")
        return [directory / n for n in names]
    single = directory / "model.safetensors"
    if single.is_file():
        return [single]
    raise CheckpointError(f"checkpoint {directory}: neither model.safetensors.index.json nor "
                          "model.safetensors")


def _module_key(key: str) -> str | None:
    for old, new in _PREFIXES:
        if key.startswith(old):
            return new + key[len(old):]
    return None


def checkpoint_key(name: str) -> str:
    """Inverse of :func:`_module_key`; the decoder's empty prefix is tried last."""
    old, new = next(p for p in sorted(_PREFIXES, key=lambda p: -len(p[1])) if name.startswith(p[1]))
    return old + name[len(new):]


def load_weights(module: nn.Module, directory: str | Path, strict: bool = True,
                 ignore: tuple[str, ...] = ()) -> None:
    """Assign every parameter of ``module`` from the checkpoint, one shard in memory at a time, keeping the
    stored dtype (bf16 for the published weights).

    Names, shapes and dtype kinds are checked first by :func:`vlga.weights.check`, from the shard headers
    (no tensor read), with keys named as in the checkpoint; ``strict=False`` tolerates unexpected (and
    missing) tensors; checkpoint keys in ``ignore`` are skipped.
    """
    expected = {checkpoint_key(name): TensorInfo.of(p) for name, p in module.named_parameters()}
    files = shard_files(directory)
    found: dict[str, TensorInfo] = {}
    source: dict[str, Path] = {}
    for file in files:
        with safe_open(str(file), framework="pt") as f:
            for key in (k for k in f.keys() if k not in ignore):
                info = f.get_slice(key)
                if info.get_dtype() not in _DTYPES:
                    raise CheckpointError(f"{file}: tensor '{key}' has dtype {info.get_dtype()}, which vlga does "
                                          "not read")
                found[key] = TensorInfo(tuple(info.get_shape()), _DTYPES[info.get_dtype()])
                source[key] = file
    weights.check(found, expected, f"checkpoint {directory}", strict=strict)
    for file in files:
        with safe_open(str(file), framework="pt") as f:
            state = {_module_key(key): f.get_tensor(key) for key in found if source[key] == file and key in expected}
        module.load_state_dict(state, strict=False, assign=True)
        del state
