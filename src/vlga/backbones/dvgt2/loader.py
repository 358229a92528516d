"""Load the published DVGT-2 checkpoint (plain state dict, .pt/.pth or .safetensors) into ``DVGT2``, strictly.

Key map: the published model (wzzheng/DVGT dvgt/models/architectures/dvgt2.py, commit 51cf3f6) is
``aggregator`` + ``point_head`` + ``ego_pose_head``; the backbone is ``aggregator.*`` with the prefix
stripped, and a state dict saved from ``DVGT2`` itself (no prefix) loads as is. A ``{"model": ...}``
wrapper (DVGT-2's trainer format) is unwrapped.
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file
from torch import Tensor

from vlga.backbones.dvgt2.config import DVGT2Config
from vlga.backbones.dvgt2.model import DVGT2

PREFIX = "aggregator."
# The published heads (DPT point head, ego-pose / trajectory head): VLGA reads the backbone features only.
IGNORED_PREFIXES = ("point_head.", "ego_pose_head.")


class CheckpointError(ValueError):
    """The checkpoint does not fit the model; the one-line message names the file and the first bad key."""


def map_key(key: str) -> str | None:
    """Published checkpoint key -> ``DVGT2`` state-dict key, or None for a head ignored on purpose."""
    if key.startswith(IGNORED_PREFIXES):
        return None
    return key.removeprefix(PREFIX)


def read_state_dict(path: Path) -> dict[str, Tensor]:
    """-> the raw tensors of a .safetensors or torch (weights_only) file, unwrapping ``{"model": ...}``."""
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        if path.suffix == ".safetensors":
            return load_file(str(path))
        state = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except (pickle.UnpicklingError, RuntimeError, SafetensorError) as err:
        lines = str(err).strip().splitlines() or [type(err).__name__]
        raise CheckpointError(f"{path}: not a plain weights-only state dict ({lines[0]})") from err
    if isinstance(state, Mapping) and isinstance(state.get("model"), Mapping):
        state = state["model"]
    if not isinstance(state, Mapping):
        raise CheckpointError(f"{path}: expected a state dict, got {type(state).__name__}")
    return dict(state)


def map_state_dict(state: Mapping[str, Tensor], path: Path) -> dict[str, Tensor]:
    """Apply ``map_key``; two source keys landing on one target key is an error naming it."""
    mapped: dict[str, Tensor] = {}
    for key, value in state.items():
        target = map_key(key)
        if target is None:
            continue
        if not isinstance(value, Tensor):
            raise CheckpointError(f"{path}: key '{key}' holds a {type(value).__name__}, not a tensor")
        if target in mapped:
            raise CheckpointError(f"{path}: key '{key}' duplicates '{target}' (both prefixed and bare)")
        mapped[target] = value
    return mapped


def check_state_dict(
    mapped: Mapping[str, Tensor], expected: Mapping[str, Tensor], path: Path, strict: bool
) -> None:
    """Raise one line naming counts and first missing / unexpected / mis-shaped key; shapes checked always."""
    missing = [k for k in expected if k not in mapped]
    unexpected = [k for k in mapped if k not in expected]
    misshaped = [k for k in mapped if k in expected and mapped[k].shape != expected[k].shape]
    problems = []
    if misshaped:
        k = misshaped[0]
        file_shape, model_shape = tuple(mapped[k].shape), tuple(expected[k].shape)
        problems.append(f"{len(misshaped)} mis-shaped (first '{k}': file {file_shape}, model {model_shape})")
    if strict and missing:
        problems.append(f"{len(missing)} missing (first '{missing[0]}')")
    if strict and unexpected:
        problems.append(f"{len(unexpected)} unexpected (first '{unexpected[0]}')")
    if problems:
        raise CheckpointError(f"{path}: " + "; ".join(problems))


def load_dvgt2(checkpoint_path: str | Path, config: DVGT2Config | None = None, strict: bool = True) -> DVGT2:
    """Build ``DVGT2(config or full preset)`` on CPU in eval mode and load the checkpoint's backbone weights.

    ``strict=False`` tolerates missing and unexpected keys (missing ones keep their random init); a shape
    mismatch always fails.
    """
    path = Path(checkpoint_path)
    config = config or DVGT2Config.preset("full")
    mapped = map_state_dict(read_state_dict(path), path)
    # Build without initialising 1.2 B parameters that the checkpoint overwrites anyway.
    with torch.device("meta"):
        model = DVGT2(config)
    expected = model.state_dict()
    check_state_dict(mapped, expected, path, strict)
    model.to_empty(device="cpu")
    if strict:
        model.load_state_dict(mapped)
    else:
        fresh = DVGT2(config).state_dict()
        model.load_state_dict({k: mapped.get(k, fresh[k]) for k in expected})
    model.reset_buffers()
    return model.eval()
