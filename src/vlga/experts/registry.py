"""Expert registry backed by the ``vlga.experts`` entry-point group.

Discovery reads package metadata only; an expert's module is imported when it is first asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from vlga.config import ConfigError, from_dict
from vlga.experts.base import Expert

GROUP = "vlga.experts"
HOW_TO_REGISTER = (f'register one under the "{GROUP}" entry-point group, e.g. in pyproject.toml: '
                   f'[project.entry-points."{GROUP}"] my_expert = "my_pkg.experts:MyExpert"')


class ExpertRegistryError(LookupError):
    pass


@dataclass(frozen=True)
class ExpertEntry:
    name: str
    origin: str  # distribution name, or "<runtime>" for register()
    target: str  # "module:Class"


_runtime: dict[str, type[Expert]] = {}


def _discovered() -> dict[str, list[tuple[ExpertEntry, EntryPoint]]]:
    found: dict[str, list[tuple[ExpertEntry, EntryPoint]]] = {}
    for ep in entry_points(group=GROUP):
        dist = ep.dist.name if ep.dist is not None else "<unknown distribution>"
        entries = found.setdefault(ep.name, [])
        # One distribution seen through two metadata paths (editable installs) is not a conflict.
        if all((e.origin, e.target) != (dist, ep.value) for e, _ in entries):
            entries.append((ExpertEntry(ep.name, dist, ep.value), ep))
    return found


def available() -> list[ExpertEntry]:
    """Every registered expert with its origin, sorted by name; conflicting claims are all listed."""
    entries = [e for claims in _discovered().values() for e, _ in claims]
    entries += [ExpertEntry(n, "<runtime>", f"{c.__module__}:{c.__qualname__}") for n, c in _runtime.items()]
    return sorted(entries, key=lambda e: (e.name, e.origin))


def register(name: str, cls: type[Expert]) -> None:
    """Register an expert class in this process (scripts, notebooks); packages should use entry points."""
    if name in _runtime or name in _discovered():
        raise ExpertRegistryError(f"expert '{name}' is already registered")
    if not (isinstance(cls, type) and issubclass(cls, Expert)):
        raise ExpertRegistryError(f"expert '{name}': {cls!r} is not a subclass of vlga.experts.Expert")
    _runtime[name] = cls


def unregister(name: str) -> None:
    _runtime.pop(name, None)


def get(name: str) -> type[Expert]:
    """Resolve a registered name to its Expert class, importing its module now."""
    if name in _runtime:
        return _runtime[name]
    claims = _discovered().get(name)
    if not claims:
        names = sorted({e.name for e in available()})
        raise ExpertRegistryError(f"unknown expert '{name}' (available: {', '.join(names) or 'none'}); "
                                  f"{HOW_TO_REGISTER}")
    if len(claims) > 1:
        who = " and ".join(f"{e.origin} ({e.target})" for e, _ in claims)
        raise ExpertRegistryError(f"expert '{name}' is claimed by two distributions: {who}; uninstall one")
    entry, ep = claims[0]
    try:
        cls = ep.load()
    except Exception as exc:  # noqa: BLE001 - any plugin failure is reported with its origin
        raise ExpertRegistryError(f"expert plugin '{name}' from {entry.origin} ({entry.target}) failed to "
                                  f"import: {type(exc).__name__}: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Expert)):
        raise ExpertRegistryError(f"expert plugin '{name}' from {entry.origin}: {entry.target} is not a "
                                  "subclass of vlga.experts.Expert")
    return cls


def build(name: str, type_name: str, config: Mapping[str, Any] | None) -> Expert:
    """Build expert ``type_name`` from its YAML block; ``name`` is its key in the model config."""
    cls = get(type_name)
    cfg = from_dict(cls.Config, config, f"model.experts.{name}.config")
    try:
        return cls(cfg)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"model.experts.{name}: {exc}") from exc
