"""Pretrained feature sources, implemented natively and loaded from their published checkpoints: Qwen3-VL
(the understanding expert's vision tower and decoder layout) and the geometry backbones behind
:class:`GeometryBackbone` (DVGT-2 built in; others register under the ``vlga.backbones`` entry-point
group). Importing this package imports no backbone implementation.
"""

from vlga.backbones.base import GeometryBackbone
from vlga.backbones.registry import (
    BackboneRegistryError,
    BackboneSpec,
    available,
    build,
    get,
    register,
    unregister,
)

__all__ = ["BackboneRegistryError", "BackboneSpec", "GeometryBackbone", "available", "build", "get", "register",
           "unregister"]
