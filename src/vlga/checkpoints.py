"""Weights in and out: Lightning ``.ckpt`` (resume) and safetensors (export). Nothing is ever unpickled."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import load_file, save
from torch import nn

from vlga.atomic import atomic_write_bytes


class CheckpointError(ValueError):
    """A checkpoint file is missing, unreadable or does not match the model; the message names it."""


def latest_checkpoint(path: str | Path) -> Path:
    """``path`` itself if a file; for a run directory the newest ``last.ckpt`` (or any ``.ckpt``) under it."""
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise CheckpointError(f"{path}: no such checkpoint file or run directory")
    found = sorted(path.rglob("last*.ckpt"), key=lambda p: p.stat().st_mtime) or \
        sorted(path.rglob("*.ckpt"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise CheckpointError(f"{path}: no .ckpt file under this directory (run `vlga fit` first)")
    return found[-1]


def external_prefixes(policy: nn.Module, frozen_only: bool = False) -> dict[str, str]:
    """state-dict prefix -> source file, for the parts the experts load from their own files at build time
    (only those now frozen, with ``frozen_only``: what a checkpoint may leave out)."""
    out = {}
    for name, expert in policy.mot.experts.items():
        for part in expert.external_parts():
            module = expert.get_submodule(part) if part else expert
            if not frozen_only or not any(p.requires_grad for p in module.parameters()):
                prefix = f"mot.experts.{name}." + (f"{part}." if part else "")
                out[prefix] = _source_of(expert, part)
    return out


def _source_of(expert: nn.Module, part: str) -> str:
    c = expert.config
    return str(getattr(c, "backbone_checkpoint", None) if part == "backbone" else getattr(c, "checkpoint", None))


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
    def read(path: str | Path, prefer_ema: bool = True) -> "Checkpoint":
        path = latest_checkpoint(path)
        try:
            if path.suffix == ".safetensors":
                return Checkpoint(path, load_file(str(path)), {})
            raw = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - any read failure becomes one line naming the file
            raise CheckpointError(f"{path}: cannot read checkpoint ({type(exc).__name__}: {exc})".splitlines()[0]) from exc
        if "state_dict" not in raw:
            raise CheckpointError(f"{path}: not a Lightning checkpoint (no 'state_dict')")
        state = {k.removeprefix("policy."): v for k, v in raw["state_dict"].items() if k.startswith("policy.")}
        ema = raw.get("vlga_ema") if prefer_ema else None
        for name, value in (ema or {}).items():
            state[f"mot.experts.{name}"] = value
        return Checkpoint(path, state, raw.get("hyper_parameters", {}))


def load_weights(policy: nn.Module, source: str | Path | Checkpoint, strict: bool = True) -> None:
    """Load into ``policy``; any missing, unexpected or mis-shaped key fails naming it before anything changes."""
    ckpt = source if isinstance(source, Checkpoint) else Checkpoint.read(source)
    state, where = ckpt.state, ckpt.path
    own = policy.state_dict()
    # Exports omit training-only parts (the pointmap decoder) and checkpoints omit frozen parts that the
    # experts already loaded from their own files; their absence is expected.
    optional = _training_only_prefixes(policy) + tuple(external_prefixes(policy))
    missing = [k for k in own if k not in state and not k.startswith(optional)]
    unexpected = [k for k in state if k not in own]
    shaped = [k for k in state if k in own and state[k].shape != own[k].shape]
    if shaped:
        k = shaped[0]
        raise CheckpointError(f"{where}: tensor '{k}' has shape {tuple(state[k].shape)}, model expects "
                              f"{tuple(own[k].shape)} ({len(shaped)} mis-shaped)")
    if strict and (missing or unexpected):
        k = (missing or unexpected)[0]
        kind = "missing" if missing else "unexpected"
        raise CheckpointError(f"{where}: {kind} key '{k}' ({len(missing)} missing, {len(unexpected)} unexpected)")
    policy.load_state_dict(state, strict=False)


def load_module_file(module: nn.Module, path: str | Path, label: str) -> None:
    """A safetensors file into ``module``, strictly: a missing, unexpected or mis-shaped tensor fails with one
    line naming the file, ``label`` (the config key that named it) and the tensor, before anything changes."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{label} {path}: no such file")
    try:
        state = load_file(str(path))
    except Exception as exc:  # noqa: BLE001 - any read failure becomes one line naming the file
        raise CheckpointError(f"{label} {path}: cannot read safetensors ({type(exc).__name__}: {exc})"
                              .splitlines()[0]) from exc
    own = module.state_dict()
    missing, unexpected = [k for k in own if k not in state], [k for k in state if k not in own]
    if missing or unexpected:
        what = f"missing '{missing[0]}'" if missing else f"unexpected '{unexpected[0]}'"
        raise CheckpointError(f"{label} {path}: {what} ({len(missing)} missing, {len(unexpected)} unexpected)")
    bad = [k for k in own if own[k].shape != state[k].shape]
    if bad:
        raise CheckpointError(f"{label} {path}: '{bad[0]}' has shape {tuple(state[bad[0]].shape)}, expected "
                              f"{tuple(own[bad[0]].shape)}")
    module.load_state_dict(state)


def _training_only_prefixes(policy: nn.Module) -> tuple[str, ...]:
    return tuple(f"mot.experts.{n}.{part}." for n, e in policy.mot.experts.items() for part in e.training_only_parts)


def inference_state_dict(policy: nn.Module) -> dict[str, torch.Tensor]:
    """Weights an inference deployment needs: everything but the experts' training-only parts."""
    drop = _training_only_prefixes(policy)
    return {k: v.detach().contiguous().cpu() for k, v in policy.state_dict().items() if not k.startswith(drop)}


def export_safetensors(policy: nn.Module, out: str | Path) -> Path:
    out = Path(out)
    if out.exists():
        raise CheckpointError(f"{out}: already exists; refusing to overwrite (choose another --out)")
    return atomic_write_bytes(out, save(inference_state_dict(policy), metadata={"format": "pt", "producer": "vlga"}))
