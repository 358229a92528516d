"""Expert registry backed by the ``vlga.experts`` entry-point group (see :mod:`vlga.registry`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vlga.config import ConfigError, from_dict, resolve_preset
from vlga.experts.base import Expert
from vlga.registry import Registry, RegistryError

GROUP = "vlga.experts"


class ExpertRegistryError(RegistryError):
    pass


#: Names a config may still carry from before UniDriveVLA's experts took the canonical ones (CHANGELOG).
RENAMED = {
    "unidrivevla_perception": ("perception", "the paper's P; the learned-query look-alike was removed"),
    "unidrivevla_action": ("action", "the paper's A; the summed-conditioning look-alike was removed"),
}
REGISTRY: Registry[type[Expert]] = Registry(GROUP, Expert, "expert", ExpertRegistryError, RENAMED)
available, register, unregister, get = REGISTRY.available, REGISTRY.register, REGISTRY.unregister, REGISTRY.get


def build(name: str, type_name: str, config: Mapping[str, Any] | None,
          where: str = "model.policy.experts") -> Expert:
    """Build expert ``type_name`` from its YAML block (``preset: <name>`` plus overrides, see
    :func:`vlga.config.resolve_preset`); ``name`` is its key under ``where``."""
    cls = get(type_name)
    path = f"{where}.{name}"
    cfg = from_dict(cls.Config, resolve_preset(config, cls.presets, f"{path}.config"), f"{path}.config")
    try:
        return cls(cfg)
    except ConfigError as exc:  # raised by the expert about a key of its own block: "config.<key>: ..."
        raise ConfigError(f"{path}.{exc}") from exc
    except (ValueError, TypeError, RegistryError) as exc:  # e.g. an unknown backbone it names
        raise ConfigError(f"{path}: {exc}") from exc
