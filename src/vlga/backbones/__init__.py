"""Geometry backbones, the plug-in kind behind :class:`GeometryBackbone`: DVGT-2 built in (implemented natively
and loaded from its published checkpoint), others registered under the ``vlga.backbones`` entry-point group.
Importing this package imports no backbone implementation.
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
