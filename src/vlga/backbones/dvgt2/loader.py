"""The published DVGT-2 checkpoint layout (plain state dict, .pt/.pth or .safetensors) -> ``DVGT2`` keys.

Key map: the published model (wzzheng/DVGT dvgt/models/architectures/dvgt2.py, commit 51cf3f6) is
``aggregator`` + ``point_head`` + ``ego_pose_head``; the backbone is ``aggregator.*`` with the prefix
stripped, and a state dict saved from ``DVGT2`` itself (no prefix) loads as is. A ``{"model": ...}``
wrapper (DVGT-2's trainer format) is unwrapped. The checks themselves are :mod:`vlga.weights`'.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from torch import Tensor

from vlga import weights
from vlga.weights import CheckpointError

PREFIX = "aggregator."
# The published heads (DPT point head, ego-pose / trajectory head): VLGA reads the backbone features only.
IGNORED_PREFIXES = ("point_head.", "ego_pose_head.")


def map_key(key: str) -> str | None:
    """Published checkpoint key -> ``DVGT2`` state-dict key, or None for a head ignored on purpose."""
    if key.startswith(IGNORED_PREFIXES):
        return None
    return key.removeprefix(PREFIX)


def read_state_dict(path: Path) -> dict[str, Tensor]:
    """-> the raw tensors of a .safetensors or torch (weights_only) file, unwrapping ``{"model": ...}``."""
    state = weights.read_file(path)
    if isinstance(state, Mapping) and isinstance(state.get("model"), Mapping):
        state = state["model"]
    return weights.as_tensors(state, str(path))


def map_state_dict(state: Mapping[str, Tensor], path: Path) -> dict[str, Tensor]:
    """Apply ``map_key``; two source keys landing on one target key is an error naming it."""
    mapped: dict[str, Tensor] = {}
    for key, value in state.items():
        target = map_key(key)
        if target is None:
            continue
        if target in mapped:
            raise CheckpointError(f"{path}: key '{key}' duplicates '{target}' (both prefixed and bare)")
        mapped[target] = value
    return mapped
