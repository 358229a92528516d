"""Policy weights in and out: Lightning ``.ckpt`` (resume; a sharded run's is a directory,
:mod:`vlga.sharded_checkpoint`) and safetensors (export), read and checked by :mod:`vlga.weights`. Nothing
is ever unpickled."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import save

from vlga import weights
from vlga.atomic import atomic_write_bytes
from vlga.config import from_dict
from vlga.policy import EXPERTS_PREFIX, PolicyConfig, VLGAPolicy, load_policy_config
from vlga.quantization import quantize_frozen
from vlga.sharded_checkpoint import is_sharded_checkpoint, read_whole
from vlga.weights import CheckpointError


def latest_checkpoint(path: str | Path) -> Path:
    """``path`` itself if a file or a sharded run's checkpoint directory; for a run directory the newest
    ``last.ckpt`` (or any ``.ckpt``, either kind) under it."""
    path = Path(path)
    if path.is_file() or is_sharded_checkpoint(path):
        return path
    if not path.is_dir():
        raise CheckpointError(f"{path}: no such checkpoint file or run directory")
    found = sorted(path.rglob("last*.ckpt"), key=lambda p: p.stat().st_mtime) or \
        sorted(path.rglob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise CheckpointError(f"{path}: no .ckpt file under this directory (run `vlga fit` first)")
    return found[-1]


def external_prefixes(policy: VLGAPolicy, frozen_only: bool = False) -> dict[str, str]:
    """state-dict prefix -> source file, for the parts the experts load from their own files at build time
    (their ``external_weights``; only those now frozen, with ``frozen_only``: what a checkpoint may leave out)."""
    out = {}
    for name, expert in policy.experts.items():
        for part, source in expert.external_weights().items():
            module = expert.get_submodule(part) if part else expert
            if not frozen_only or not any(p.requires_grad for p in module.parameters()):
                out[f"{EXPERTS_PREFIX}{name}." + (f"{part}." if part else "")] = source
    return out


@dataclass(frozen=True)
class Checkpoint:
    """One read of a ``.safetensors`` export or a Lightning ``.ckpt``.

    state: policy weights (EMA where the checkpoint has them); a ``.ckpt`` leaves out frozen parts reloaded
    from their own files, so those keys are simply absent. hyper_parameters: empty for an export.
    """

    path: Path
    state: dict[str, torch.Tensor]
    hyper_parameters: dict

    @staticmethod
    def read(path: str | Path, prefer_ema: bool = True) -> Checkpoint:
        path = latest_checkpoint(path)
        raw = read_whole(path) if is_sharded_checkpoint(path) else weights.read_file(path)
        if path.suffix == ".safetensors":
            return Checkpoint(path, raw, {})
        if not isinstance(raw, dict) or "state_dict" not in raw:
            raise CheckpointError(f"{path}: not a Lightning checkpoint (no 'state_dict')")
        state = {k.removeprefix("policy."): v for k, v in raw["state_dict"].items() if k.startswith("policy.")}
        ema = raw.get("vlga_ema") if prefer_ema else None
        for name, value in (ema or {}).items():  # EMA names are relative to the experts
            state[f"{EXPERTS_PREFIX}{name}"] = value
        return Checkpoint(path, state, raw.get("hyper_parameters", {}))


def load_weights(policy: VLGAPolicy, source: str | Path | Checkpoint, strict: bool = True) -> None:
    """Load into ``policy``; any missing, unexpected or mis-shaped key fails naming it before anything changes."""
    ckpt = source if isinstance(source, Checkpoint) else Checkpoint.read(source)
    # Exports omit training-only parts (the pointmap decoder) and checkpoints omit frozen parts that the
    # experts already loaded from their own files; their absence is expected.
    optional = _training_only_prefixes(policy) + tuple(external_prefixes(policy))
    weights.load(policy, ckpt.state, str(ckpt.path), strict=strict, optional=optional)


def load_policy(checkpoint: str | Path, config_path: str | None = None, quantize: str = "none") -> VLGAPolicy:
    """A policy with its weights, from a Lightning ``.ckpt`` (its own policy config and dropped experts
    unless ``config_path`` is given) or from an exported ``.safetensors`` plus the ``configs/model/*.yaml``
    it was built from (with the dropped experts removed). ``quantize`` (:mod:`vlga.quantization`): a
    ``.ckpt``'s float weights are quantized after loading; an export must hold the weights as the model runs
    them (``vlga export --quantize``), and loads strictly into the quantized model."""
    ckpt = Checkpoint.read(checkpoint)
    hp, drop = ckpt.hyper_parameters, ()
    if config_path:
        config, where = load_policy_config(config_path), str(config_path)
    elif ckpt.path.suffix == ".ckpt":
        if "policy" not in hp:
            raise CheckpointError(f"{ckpt.path}: no vlga policy hyper-parameters; pass the model config too")
        where, drop = f"{ckpt.path}:hyper_parameters.policy", hp.get("drop_experts") or ()
        config = from_dict(PolicyConfig, hp["policy"], where)
    else:
        raise CheckpointError(f"{ckpt.path}: a .safetensors export needs the model config (planner_config)")
    policy = VLGAPolicy(config, where, drop, f"{ckpt.path}:hyper_parameters.drop_experts")
    if ckpt.path.suffix == ".ckpt":
        load_weights(policy, ckpt)
        quantize_frozen(policy, quantize)
    else:
        quantize_frozen(policy, quantize)
        load_weights(policy, ckpt)
    return policy


def _training_only_prefixes(policy: VLGAPolicy) -> tuple[str, ...]:
    return tuple(f"{EXPERTS_PREFIX}{n}.{part}." for n, e in policy.experts.items() for part in e.training_only_parts)


def inference_state_dict(policy: VLGAPolicy) -> dict[str, torch.Tensor]:
    """Weights an inference deployment needs: everything but the experts' training-only parts."""
    drop = _training_only_prefixes(policy)
    return {k: v.detach().contiguous().cpu() for k, v in policy.state_dict().items() if not k.startswith(drop)}


def check_export_target(out: str | Path, overwrite: bool = False) -> Path:
    """``out`` as a path an export may write: not a directory, and not an existing file unless ``overwrite``."""
    out = Path(out)
    if out.is_dir():
        raise CheckpointError(f"{out}: --out names a directory; give a .safetensors file path")
    if out.exists() and not overwrite:
        raise CheckpointError(f"{out}: already exists; choose another --out, or pass --force to replace it")
    return out


def export_safetensors(policy: VLGAPolicy, out: str | Path, overwrite: bool = False) -> Path:
    """Write the inference weights to ``out`` atomically (see :func:`check_export_target`)."""
    out = check_export_target(out, overwrite)
    return atomic_write_bytes(out, save(inference_state_dict(policy), metadata={"format": "pt", "producer": "vlga"}))
