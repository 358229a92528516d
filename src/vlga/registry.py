"""Plug-in registries over entry-point groups (``vlga.experts``, ``vlga.backbones``).

Discovery reads package metadata only; a plug-in's module is imported when it is first asked for. Unknown
names, two distributions claiming one name and plug-ins that fail to import or are not of the registry's
base class all fail with one line naming the plug-in and its origin; a name the registry retired fails with
one line naming what replaces it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Generic, TypeVar

T = TypeVar("T", bound=type)


class RegistryError(LookupError):
    """A registered name is unknown, claimed twice or broken; the message names it and its origin."""


@dataclass(frozen=True)
class RegistryEntry:
    name: str
    origin: str  # distribution name, or "<runtime>" for register()
    target: str  # "module:Class"


class Registry(Generic[T]):
    """``kind`` names the plug-ins in messages ("expert"); ``base`` is the class every plug-in subclasses;
    ``renamed`` maps a retired name to (its replacement, why), reported when a config still asks for it."""

    def __init__(self, group: str, base: T, kind: str, error: type[RegistryError] = RegistryError,
                 renamed: Mapping[str, tuple[str, str]] | None = None):
        self.group, self.base, self.kind, self.error = group, base, kind, error
        self.renamed = dict(renamed or {})
        self.base_name = f"{base.__module__.rsplit('.', 1)[0]}.{base.__qualname__}"
        self.how_to_register = (f'register one under the "{group}" entry-point group, e.g. in pyproject.toml: '
                                f'[project.entry-points."{group}"] my_{kind} = "my_pkg.module:My{kind.title()}"')
        self._runtime: dict[str, T] = {}

    def _discovered(self) -> dict[str, list[tuple[RegistryEntry, EntryPoint]]]:
        found: dict[str, list[tuple[RegistryEntry, EntryPoint]]] = {}
        for ep in entry_points(group=self.group):
            dist = ep.dist.name if ep.dist is not None else "<unknown distribution>"
            entries = found.setdefault(ep.name, [])
            # One distribution seen through two metadata paths (editable installs) is not a conflict.
            if all((e.origin, e.target) != (dist, ep.value) for e, _ in entries):
                entries.append((RegistryEntry(ep.name, dist, ep.value), ep))
        return found

    def available(self) -> list[RegistryEntry]:
        """Every registered plug-in with its origin, sorted by name; conflicting claims are all listed."""
        entries = [e for claims in self._discovered().values() for e, _ in claims]
        entries += [RegistryEntry(n, "<runtime>", f"{c.__module__}:{c.__qualname__}") for n, c in self._runtime.items()]
        return sorted(entries, key=lambda e: (e.name, e.origin))

    def register(self, name: str, cls: T) -> None:
        """Register a class in this process (scripts, notebooks, tests); packages should use entry points."""
        if name in self._runtime or name in self._discovered():
            raise self.error(f"{self.kind} '{name}' is already registered")
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise self.error(f"{self.kind} '{name}': {cls!r} is not a subclass of {self.base_name}")
        self._runtime[name] = cls

    def unregister(self, name: str) -> None:
        self._runtime.pop(name, None)

    def get(self, name: str) -> T:
        """Resolve a registered name to its class, importing its module now."""
        if name in self._runtime:
            return self._runtime[name]
        claims = self._discovered().get(name)
        if not claims and name in self.renamed:
            new, why = self.renamed[name]
            raise self.error(f"{self.kind} '{name}' was renamed '{new}' ({why})")
        if not claims:
            names = sorted({e.name for e in self.available()})
            raise self.error(f"unknown {self.kind} '{name}' (available: {', '.join(names) or 'none'}); "
                             f"{self.how_to_register}")
        if len(claims) > 1:
            who = " and ".join(f"{e.origin} ({e.target})" for e, _ in claims)
            raise self.error(f"{self.kind} '{name}' is claimed by two distributions: {who}; uninstall one")
        entry, ep = claims[0]
        try:
            cls = ep.load()
        except Exception as exc:  # noqa: BLE001 - any plug-in failure is reported with its origin
            raise self.error(f"{self.kind} plugin '{name}' from {entry.origin} ({entry.target}) failed to "
                             f"import: {type(exc).__name__}: {exc}") from exc
        if not (isinstance(cls, type) and issubclass(cls, self.base)):
            raise self.error(f"{self.kind} plugin '{name}' from {entry.origin}: {entry.target} is not a "
                             f"subclass of {self.base_name}")
        return cls
