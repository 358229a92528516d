"""vlga.config.from_dict: the typed mapping every YAML block goes through."""

from dataclasses import dataclass, field

import pytest

from vlga.config import ConfigError, from_dict


@dataclass
class Inner:
    width: int = 4


@dataclass
class Block:
    steps: int = 1
    lr: float = 1e-3
    name: str | None = None
    depth: int | None = 2
    inner: Inner | None = None
    scales: list[float] = field(default_factory=list)
    either: int | str = 0


def test_optional_fields_take_none_and_their_type():
    b = from_dict(Block, {"name": None, "depth": None, "inner": {"width": 8}}, "m")
    assert (b.name, b.depth, b.inner) == (None, None, Inner(8))
    assert from_dict(Block, {"name": "x", "depth": 3}, "m").depth == 3


@pytest.mark.parametrize("key, value, expected", [
    ("name", 5, "m.name: expected str, got int 5"),
    ("depth", "three", "m.depth: expected int, got str 'three'"),
    ("depth", 2.5, "m.depth: expected int, got float 2.5"),
    ("inner", {"width": "wide"}, "m.inner.width: expected int, got str 'wide'"),
    ("either", 1.5, "m.either: expected int or str, got float 1.5"),
])
def test_optional_and_union_fields_refuse_other_types_naming_the_key(key, value, expected):
    with pytest.raises(ConfigError) as err:
        from_dict(Block, {key: value}, "m")
    assert str(err.value) == expected


@pytest.mark.parametrize("key", ["steps", "depth", "lr"])
def test_a_bool_is_not_a_number(key):
    with pytest.raises(ConfigError, match=rf"m.{key}: expected (int|float), got bool True"):
        from_dict(Block, {key: True}, "m")


def test_null_for_a_non_optional_field_is_refused():
    with pytest.raises(ConfigError, match="m.steps: expected int, got NoneType None"):
        from_dict(Block, {"steps": None}, "m")


def test_ints_widen_to_float_and_union_arms_keep_their_type():
    b = from_dict(Block, {"lr": 1, "scales": [1, 2.5], "either": "auto"}, "m")
    assert b.lr == 1.0 and isinstance(b.lr, float)
    assert b.scales == [1.0, 2.5] and all(isinstance(s, float) for s in b.scales)
    assert b.either == "auto"
