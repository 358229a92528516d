"""Quantized frozen experts: the linear layers of the parts no VLGA stage trains, swapped for
:class:`vlga.nn.quantized.QuantizedLinear` at inference.

Which parts: the understanding expert U and the perception expert P whole, and the geometry expert's
backbone (DVGT-2) — what the geometry and joint stages keep frozen (paper Sec. 3.5). The geometry expert's
projector and MoT layers and the planner (the action expert A) train there and stay float. A part a build
does not have (a dropped expert, a geometry expert without a backbone) is skipped.
"""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn
from torch.nn.modules.linear import NonDynamicallyQuantizableLinear

from vlga.config import ConfigError
from vlga.nn.quantized import MODES, QuantizedLinear
from vlga.policy import EXPERTS_PREFIX, VLGAPolicy

#: Paths below the experts (``<expert>`` or ``<expert>.<submodule>``) whose linear layers are quantized.
FROZEN_PARTS = ("understanding", "perception", "geometry.backbone")


def check_mode(mode: str, where: str = "quantize") -> str:
    """``mode`` if it is one of :data:`vlga.nn.quantized.MODES`; else one line naming ``where``."""
    if mode not in MODES:
        raise ConfigError(f"{where}: '{mode}' is not one of {', '.join(MODES)}")
    return mode


def quantize_frozen(policy: VLGAPolicy, mode: str, parts: Sequence[str] = FROZEN_PARTS) -> list[str]:
    """Replace every ``nn.Linear`` under ``parts`` by its ``mode`` quantized copy, in place (``none``: none).
    Returns the replaced layers' state-dict prefixes (relative to the policy). The planner is never
    quantized; naming it, or a part of it, is an error."""
    if check_mode(mode) == "none":
        return []
    planner = policy.config.planner
    replaced = []
    for part in parts:
        expert, _, sub = part.partition(".")
        if expert == planner:
            raise ValueError(f"quantize: '{part}' belongs to the planner '{planner}', which stays float")
        if expert not in policy.experts:
            continue
        try:
            root = policy.experts[expert].get_submodule(sub) if sub else policy.experts[expert]
        except AttributeError:
            continue
        prefix = f"{EXPERTS_PREFIX}{part}."
        for name, module in list(root.named_modules()):
            # nn.MultiheadAttention reads its out_proj's weight itself (PyTorch marks it with this subclass)
            if isinstance(module, nn.Linear) and not isinstance(module, NonDynamicallyQuantizableLinear):
                parent_name, _, child = name.rpartition(".")
                parent = root.get_submodule(parent_name) if parent_name else root
                setattr(parent, child, QuantizedLinear.from_linear(module, mode))
                replaced.append(prefix + name)
    return replaced
