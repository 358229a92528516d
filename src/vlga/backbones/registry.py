"""Geometry-backbone registry backed by the ``vlga.backbones`` entry-point group (see :mod:`vlga.registry`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from vlga.backbones.base import GeometryBackbone
from vlga.config import from_dict, resolve_preset
from vlga.registry import Registry, RegistryError

GROUP = "vlga.backbones"


class BackboneRegistryError(RegistryError):
    pass


REGISTRY: Registry[type[GeometryBackbone]] = Registry(GROUP, GeometryBackbone, "backbone", BackboneRegistryError)
available, register, unregister, get = REGISTRY.available, REGISTRY.register, REGISTRY.unregister, REGISTRY.get


@dataclass
class BackboneSpec:
    """A geometry backbone as a YAML names it: a registered ``type``, its ``config`` block (``preset: <name>``
    plus field overrides) and the ``weights`` file (None: random init, for tests and the demo)."""

    type: str = "dvgt2"
    config: dict[str, Any] = field(default_factory=dict)
    weights: str | None = None


def build(spec: BackboneSpec, where: str = "backbone") -> GeometryBackbone:
    """The backbone ``spec`` describes, its weights loaded strictly; config errors name ``where``.config."""
    cls = get(spec.type)
    config = from_dict(cls.Config, resolve_preset(spec.config, cls.presets, f"{where}.config"), f"{where}.config")
    return cls.from_file(config, spec.weights) if spec.weights else cls(config)
