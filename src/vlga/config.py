"""Strict dict -> dataclass mapping: YAML blocks map 1:1 onto typed config dataclasses."""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config key or value is wrong; the message names the key."""


def read_yaml(path: str | Path) -> Any:
    """A YAML file's content; a missing, unreadable or malformed file is one ConfigError naming it."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ConfigError(f"{path}: not valid YAML ({where}{problem})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot be read ({exc})") from None


def read_yaml_tree(path: str | Path) -> list[Path]:
    """Read ``path`` and every existing ``.yaml`` file its values name (relative to it), recursively, each
    once (see :func:`read_yaml`), so a syntax error anywhere is found naming its own file -> the files read."""
    read: dict[Path, Path] = {}
    todo = [Path(path)]
    while todo:
        current = todo.pop()
        if current.resolve() in read:
            continue
        read[current.resolve()] = current
        todo.extend(current.parent / v for v in _strings(read_yaml(current))
                    if v.endswith((".yaml", ".yml")) and (current.parent / v).is_file())
    return list(read.values())


def _strings(value: Any) -> Iterator[str]:
    if isinstance(value, str):
        yield value
    elif isinstance(value, Mapping):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, list):
        for v in value:
            yield from _strings(v)


def from_dict(cls: type[T], data: Mapping[str, Any] | None, where: str) -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys fail naming ``where.key`` and the valid keys, or, for
    a key in ``cls.removed_keys`` (a ClassVar mapping a retired key to what replaces it), the replacement."""
    data = dict(data or {})
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    removed = getattr(cls, "removed_keys", {})
    retired = [k for k in unknown if k in removed]
    if retired:
        raise ConfigError(f"{where}: key '{retired[0]}' was removed; {removed[retired[0]]}")
    if unknown:
        raise ConfigError(f"{where}: unknown key '{unknown[0]}' (valid keys: {', '.join(sorted(fields))})")
    required = [n for n, f in fields.items() if f.default is dataclasses.MISSING
                and f.default_factory is dataclasses.MISSING and n not in data]
    if required:
        raise ConfigError(f"{where}: missing required key '{required[0]}'")
    hints = typing.get_type_hints(cls)
    for key, value in data.items():
        data[key] = _coerce(hints[key], value, f"{where}.{key}")
    return cls(**data)


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return _coerce_union(args, value, where)
    if dataclasses.is_dataclass(tp) and isinstance(value, Mapping):
        return from_dict(tp, value, where)
    if origin is dict and isinstance(value, Mapping) and len(args) == 2:
        return {k: _coerce(args[1], v, f"{where}.{k}") for k, v in value.items()}
    if origin in (list, tuple) and isinstance(value, (list, tuple)):
        inner = args[0] if args else Any
        items = [_coerce(inner, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    # bool is an int subclass in Python; `steps: true` is a typo, not 1.
    if tp in (int, float, str, bool) and (not isinstance(value, tp) or (tp is not bool and isinstance(value, bool))):
        raise ConfigError(f"{where}: expected {tp.__name__}, got {type(value).__name__} {value!r}")
    return value


def _coerce_union(args: tuple[Any, ...], value: Any, where: str) -> Any:
    """``X | None`` and other unions: None where the union allows it, else the first arm that takes the value."""
    if value is None:
        if type(None) in args:
            return None
        raise ConfigError(f"{where}: expected {_union_name(args)}, got null")
    errors = []
    for arm in args:
        if arm is type(None):
            continue
        try:
            return _coerce(arm, value, where)
        except ConfigError as exc:
            errors.append(exc)
    if len(errors) == 1:
        raise errors[0]
    raise ConfigError(f"{where}: expected {_union_name(args)}, got {type(value).__name__} {value!r}")


def _union_name(args: tuple[Any, ...]) -> str:
    return " or ".join("null" if a is type(None) else getattr(a, "__name__", str(a)) for a in args)


def resolve_preset(block: Mapping[str, Any] | None, presets: Mapping[str, Mapping[str, Any]],
                   where: str) -> dict[str, Any]:
    """A YAML block naming ``preset: <name>`` -> that preset with the block's other keys laid over it;
    nested mappings merge key by key (``vision: {depth: 3}`` changes one field of the preset's vision)."""
    block = dict(block or {})
    name = block.pop("preset", None)
    if name is None:
        return block
    if name not in presets:
        raise ConfigError(f"{where}.preset: unknown preset '{name}' (available: {', '.join(presets) or 'none'})")
    return _merged(presets[name], block)


def _merged(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merged(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), Mapping) \
            else value
    return out
