"""The one strict weight loader: a weights file (a backbone release, a pretrained expert, a vlga checkpoint or
export) is read without unpickling and checked against the module name by name, shape by shape and dtype
kind by kind before any tensor is copied. Every failure is one :class:`CheckpointError` line naming the file
and the first bad key.

Dtype policy: floating-point tensors may change precision (cast into the module's dtype on copy, or kept as
stored with ``keep_dtype``, e.g. a bf16 VLM built on the meta device); a float tensor for an integer or bool
entry, or the reverse, is an error; so is a float tensor for a quantized (int8 or FP8) entry, or the reverse.
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file
from torch import Tensor, nn


_FP8_DTYPES = (torch.float8_e4m3fn, torch.float8_e5m2)


class CheckpointError(ValueError):
    """A weights file is missing, unreadable or does not fit the model; the message names the file and key."""


@dataclass(frozen=True)
class TensorInfo:
    """What the check compares: the shape and the dtype (its kind decides compatibility)."""

    shape: tuple[int, ...]
    dtype: torch.dtype

    @staticmethod
    def of(tensor: Tensor) -> TensorInfo:
        return TensorInfo(tuple(tensor.shape), tensor.dtype)

    @property
    def kind(self) -> str:
        """float | fp8 | int8 | integer | bool: quantized weights (int8, FP8) are kinds of their own, so a float
        file never loads into a quantized layer (or the reverse) by a silent cast."""
        if self.dtype in _FP8_DTYPES:
            return "fp8"
        if self.dtype.is_floating_point:
            return "float"
        if self.dtype == torch.int8:
            return "int8"
        return "bool" if self.dtype == torch.bool else "integer"


def read_file(path: str | Path) -> Any:
    """A ``.safetensors`` file as a tensor dict, anything else with ``torch.load(weights_only=True)``."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        if path.suffix == ".safetensors":
            return load_file(str(path))
        return torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except (pickle.UnpicklingError, RuntimeError, SafetensorError, EOFError, OSError) as err:
        lines = str(err).strip().splitlines() or [type(err).__name__]
        raise CheckpointError(f"{path}: not a plain weights-only file ({lines[0]})") from err


def as_tensors(state: Any, where: str) -> dict[str, Tensor]:
    """``state`` checked to be a mapping of names to tensors."""
    if not isinstance(state, Mapping):
        raise CheckpointError(f"{where}: expected a state dict, got {type(state).__name__}")
    for key, value in state.items():
        if not isinstance(value, Tensor):
            raise CheckpointError(f"{where}: key '{key}' holds a {type(value).__name__}, not a tensor")
    return dict(state)


def check(found: Mapping[str, TensorInfo], expected: Mapping[str, TensorInfo], where: str, *,
          strict: bool = True, optional: tuple[str, ...] = ()) -> None:
    """Raise one line listing what does not fit: missing keys (unless under an ``optional`` prefix),
    mis-shaped ones, ones of the wrong dtype kind, unexpected ones. ``strict=False`` tolerates missing and
    unexpected keys, never shapes or kinds. Keys are named as the two mappings name them."""
    missing = [k for k in expected if k not in found and not k.startswith(optional)]
    unexpected = [k for k in found if k not in expected]
    common = [k for k in found if k in expected]
    misshaped = [k for k in common if found[k].shape != expected[k].shape]
    wrong_kind = [k for k in common if found[k].kind != expected[k].kind]
    problems = []
    if missing and strict:
        problems.append(f"{len(missing)} missing (first: '{missing[0]}')")
    if misshaped:
        k = misshaped[0]
        problems.append(f"{len(misshaped)} mis-shaped (first: '{k}' is {list(found[k].shape)}, the model "
                        f"expects {list(expected[k].shape)})")
    if wrong_kind:
        k = wrong_kind[0]
        problems.append(f"{len(wrong_kind)} of the wrong dtype (first: '{k}' is {found[k].dtype}, the model "
                        f"expects {expected[k].kind})")
    if unexpected and strict:
        problems.append(f"{len(unexpected)} unexpected (first: '{unexpected[0]}')")
    if problems:
        raise CheckpointError(f"{where}: " + "; ".join(problems))


def load(module: nn.Module, state: Mapping[str, Tensor], where: str, *, strict: bool = True,
         optional: tuple[str, ...] = (), keep_dtype: bool = False) -> None:
    """Check ``state`` against ``module.state_dict()`` (see :func:`check`), then copy it in; with
    ``keep_dtype`` the module takes the stored tensors as they are (``assign``, no copy)."""
    expected = {k: TensorInfo.of(v) for k, v in module.state_dict().items()}
    check({k: TensorInfo.of(v) for k, v in state.items()}, expected, where, strict=strict, optional=optional)
    module.load_state_dict({k: v for k, v in state.items() if k in expected}, strict=False, assign=keep_dtype)
