"""vlga.weights, the one strict loader: every mismatch is counted and its first key named in one line, before
anything is copied; floating-point precision may change, the dtype kind may not; nothing is unpickled."""

import pickle

import pytest
import torch
from safetensors.torch import save_file
from torch import nn

from vlga import weights
from vlga.weights import CheckpointError, TensorInfo


def module() -> nn.Module:
    m = nn.Sequential(nn.Linear(3, 4), nn.Linear(4, 2))
    m.register_buffer("steps", torch.zeros(2, dtype=torch.long))
    return m


def test_every_kind_of_mismatch_is_counted_and_named_in_one_line():
    own = module().state_dict()
    state = {k: v.clone() for k, v in own.items() if k != "0.bias"}
    state["1.weight"] = torch.zeros(2, 5)
    state["steps"] = torch.zeros(2)
    state["extra"] = torch.zeros(1)
    with pytest.raises(CheckpointError) as err:
        weights.load(module(), state, "w.safetensors")
    assert str(err.value) == (
        "w.safetensors: 1 missing (first: '0.bias'); 1 mis-shaped (first: '1.weight' is [2, 5], the model "
        "expects [2, 4]); 1 of the wrong dtype (first: 'steps' is torch.float32, the model expects integer); "
        "1 unexpected (first: 'extra')")


def test_nothing_changes_when_the_check_fails():
    target = module()
    before = {k: v.clone() for k, v in target.state_dict().items()}
    state = {k: torch.ones_like(v) for k, v in before.items()}
    state["1.bias"] = torch.ones(3)
    with pytest.raises(CheckpointError, match="mis-shaped"):
        weights.load(target, state, "w")
    assert all(torch.equal(v, before[k]) for k, v in target.state_dict().items())


def test_optional_prefixes_and_non_strict_loading():
    target = module()
    state = {k: torch.full_like(v, 2) for k, v in target.state_dict().items() if not k.startswith("1.")}
    weights.load(target, state, "w", optional=("1.",))
    assert torch.equal(target[0].weight, torch.full((4, 3), 2.0))
    with pytest.raises(CheckpointError, match=r"2 missing \(first: '1.weight'\)"):
        weights.load(target, state, "w")
    weights.load(target, {**state, "extra": torch.zeros(1)}, "w", strict=False)  # missing and unexpected
    with pytest.raises(CheckpointError, match="mis-shaped"):
        weights.load(target, {"0.bias": torch.zeros(5)}, "w", strict=False)  # never a shape


def test_precision_is_cast_or_kept_as_stored():
    state = {k: v.to(torch.bfloat16) if v.is_floating_point() else v for k, v in module().state_dict().items()}
    cast = module()
    weights.load(cast, state, "w")
    assert cast[0].weight.dtype == torch.float32
    torch.testing.assert_close(cast[0].weight, state["0.weight"].float())
    kept = module()
    weights.load(kept, state, "w", keep_dtype=True)
    assert kept[0].weight.dtype == torch.bfloat16 and torch.equal(kept[0].weight, state["0.weight"])


def test_files_are_read_without_unpickling(tmp_path):
    state = module().state_dict()
    save_file(state, str(tmp_path / "w.safetensors"))
    torch.save(state, tmp_path / "w.pt")
    for name in ("w.safetensors", "w.pt"):
        read = weights.as_tensors(weights.read_file(tmp_path / name), name)
        assert all(torch.equal(read[k], v) for k, v in state.items())
    with open(tmp_path / "evil.pt", "wb") as f:
        pickle.dump({"x": object()}, f)
    with pytest.raises(CheckpointError, match=r"evil.pt: not a plain weights-only file") as err:
        weights.read_file(tmp_path / "evil.pt")
    assert "\n" not in str(err.value)
    with pytest.raises(CheckpointError, match="nope.pt: no such checkpoint file"):
        weights.read_file(tmp_path / "nope.pt")
    with pytest.raises(CheckpointError, match="key 'n' holds a int, not a tensor"):
        weights.as_tensors({"n": 3}, "w.pt")


def test_info_kinds():
    assert TensorInfo.of(torch.zeros(2, dtype=torch.bfloat16)).kind == "float"
    assert TensorInfo.of(torch.zeros(2, dtype=torch.int32)).kind == "integer"
    assert TensorInfo.of(torch.zeros(2, dtype=torch.bool)).kind == "bool"


def test_quantized_weights_are_dtype_kinds_of_their_own():
    target = nn.Linear(3, 4)
    target.register_buffer("q", torch.zeros(4, 3, dtype=torch.int8))
    target.register_buffer("f8", torch.zeros(4, 3, dtype=torch.float8_e4m3fn))
    good = {k: v.clone() for k, v in target.state_dict().items()}
    weights.load(target, good, "w")
    for key, value, expects in (("q", torch.zeros(4, 3, dtype=torch.long), "int8"),
                                ("q", torch.zeros(4, 3, dtype=torch.float8_e4m3fn), "int8"),
                                ("f8", torch.zeros(4, 3), "fp8"), ("weight", torch.zeros(4, 3, dtype=torch.int8), "float"),
                                ("weight", torch.zeros(4, 3, dtype=torch.float8_e4m3fn), "float")):
        with pytest.raises(CheckpointError, match=f"'{key}' is {value.dtype}, the model expects {expects}"):
            weights.load(target, {**good, key: value}, "w")
