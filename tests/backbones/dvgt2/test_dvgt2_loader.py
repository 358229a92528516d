"""Checkpoint loading at the tiny preset: round trips, published key names, one-line strict errors."""

from __future__ import annotations

import pytest
import torch
from safetensors.torch import save_file

from vlga.backbones.dvgt2 import DVGT2, DVGT2Config, load_dvgt2
from vlga.weights import CheckpointError

TINY = DVGT2Config.preset("tiny")


def _published_state(model: DVGT2) -> dict[str, torch.Tensor]:
    """The model's weights as the published full-model checkpoint names them, heads included."""
    state = {f"aggregator.{k}": v.clone() for k, v in model.state_dict().items()}
    state["point_head.scratch.output_conv2.2.weight"] = torch.zeros(4, 32, 1, 1)
    state["ego_pose_head.traj_head.0.weight"] = torch.zeros(8, 96)
    return state


@pytest.fixture
def model() -> DVGT2:
    model = DVGT2(TINY).eval()
    with torch.no_grad():
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    return model


@torch.no_grad()
@pytest.mark.parametrize("fmt", ["pt_published", "pt_wrapped", "pt_bare", "safetensors"])
def test_round_trip_gives_identical_outputs(model, tmp_path, fmt):
    if fmt == "safetensors":
        path = tmp_path / "dvgt2.safetensors"
        save_file(_published_state(model), str(path))
    else:
        path = tmp_path / "dvgt2.pt"
        state = {"pt_published": _published_state(model), "pt_bare": model.state_dict()}.get(fmt)
        torch.save(state if state is not None else {"model": _published_state(model)}, path)
    loaded = load_dvgt2(path, TINY)
    assert not loaded.training
    images = torch.rand(1, 2, 2, 3, 32, 48)
    assert torch.equal(loaded(images), model(images))


def _save(state, tmp_path):
    path = tmp_path / "bad.pt"
    torch.save(state, path)
    return path


def _assert_one_line(err: pytest.ExceptionInfo, *parts: str) -> None:
    message = str(err.value)
    assert "\n" not in message
    for part in parts:
        assert part in message


def test_missing_tensor_is_named(model, tmp_path):
    state = _published_state(model)
    del state["aggregator.cross_view_blocks.1.attn.q_norm.weight"]
    path = _save(state, tmp_path)
    with pytest.raises(CheckpointError) as err:
        load_dvgt2(path, TINY)
    _assert_one_line(err, str(path), "1 missing", "'cross_view_blocks.1.attn.q_norm.weight'")


def test_extra_tensor_is_named(model, tmp_path):
    state = _published_state(model)
    state["aggregator.camera_token"] = torch.zeros(1, 2, 32)
    path = _save(state, tmp_path)
    with pytest.raises(CheckpointError) as err:
        load_dvgt2(path, TINY)
    _assert_one_line(err, str(path), "1 unexpected", "'camera_token'")


def test_unknown_top_level_prefix_is_unexpected(model, tmp_path):
    state = _published_state(model)
    state["track_head.weight"] = torch.zeros(3)
    with pytest.raises(CheckpointError, match="'track_head.weight'"):
        load_dvgt2(_save(state, tmp_path), TINY)


def test_misshaped_tensor_is_named(model, tmp_path):
    state = _published_state(model)
    state["aggregator.patch_embed.blocks.0.attn.qkv.weight"] = torch.zeros(96, 16)
    path = _save(state, tmp_path)
    with pytest.raises(CheckpointError) as err:
        load_dvgt2(path, TINY)
    key = "'patch_embed.blocks.0.attn.qkv.weight'"
    _assert_one_line(err, str(path), "1 mis-shaped", key, "is [96, 16]", "expects [96, 32]")


def test_non_strict_tolerates_missing_and_extra_but_not_shapes(model, tmp_path):
    state = _published_state(model)
    del state["aggregator.register_token"]
    state["aggregator.camera_token"] = torch.zeros(1, 2, 32)
    loaded = load_dvgt2(_save(state, tmp_path), TINY, strict=False)
    assert torch.equal(loaded.ego_pose_token, model.ego_pose_token)
    assert loaded.register_token.shape == model.register_token.shape
    state["aggregator.ego_pose_token"] = torch.zeros(1, 3, 32)
    with pytest.raises(CheckpointError, match="mis-shaped.*'ego_pose_token'"):
        load_dvgt2(_save(state, tmp_path), TINY, strict=False)


def test_prefixed_and_bare_duplicate_is_an_error(model, tmp_path):
    state = _published_state(model)
    state["register_token"] = state["aggregator.register_token"]
    with pytest.raises(CheckpointError, match="duplicates 'register_token'"):
        load_dvgt2(_save(state, tmp_path), TINY)


def test_missing_file_is_named(tmp_path):
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        load_dvgt2(tmp_path / "nope.pt", TINY)


def test_pickled_objects_are_refused(tmp_path):
    path = _save({"model": {"x": object()}}, tmp_path)
    with pytest.raises(CheckpointError) as err:
        load_dvgt2(path, TINY)
    _assert_one_line(err, str(path), "weights-only")


def test_non_tensor_entry_is_named(model, tmp_path):
    state = _published_state(model)
    state["aggregator.depth"] = 24
    with pytest.raises(CheckpointError, match="'aggregator.depth' holds a int"):
        load_dvgt2(_save(state, tmp_path), TINY)


def test_corrupt_safetensors_is_one_line(tmp_path):
    path = tmp_path / "broken.safetensors"
    path.write_bytes(b"not a safetensors file")
    with pytest.raises(CheckpointError) as err:
        load_dvgt2(path, TINY)
    _assert_one_line(err, str(path))
