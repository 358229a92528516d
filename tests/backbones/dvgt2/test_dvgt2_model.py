"""Behaviour of the DVGT-2 backbone at the tiny preset: shapes, errors, time causality, cross-view mixing."""

from __future__ import annotations

import pytest
import torch

from vlga.backbones.dvgt2 import DVGT2, DVGT2Config
from vlga.backbones.dvgt2.positions import block_causal_mask, mrope_position_ids


def _tiny(**overrides) -> DVGT2:
    model = DVGT2(DVGT2Config(**{**vars(DVGT2Config.preset("tiny")), **overrides})).eval()
    # Published LayerScale inits (0.01, 1e-5) make every block nearly the identity; larger gammas make
    # cross-token effects clearly measurable.
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("gamma"):
                p.fill_(0.5)
    return model


def _images(t: int = 2, v: int = 3, h: int = 32, w: int = 48) -> torch.Tensor:
    return torch.rand(1, t, v, 3, h, w)


@torch.no_grad()
def test_output_shape_and_feature_dim():
    model = _tiny()
    out = model(_images())
    assert model.patch_size == 16
    assert model.feature_dim == 3 * 32
    assert out.shape == (1, 2, 3, 2, 3, 96)
    assert torch.isfinite(out).all()


@torch.no_grad()
def test_feature_layers_concatenate_in_order():
    images = _images()
    torch.manual_seed(1)
    both = _tiny(feature_layers=[0, -1])
    torch.manual_seed(1)
    last = _tiny(feature_layers=[1])
    torch.manual_seed(1)
    first = _tiny(feature_layers=[0])
    out = both(images)
    assert both.feature_dim == out.shape[-1] == 2 * 96
    torch.testing.assert_close(out[..., :96], first(images))
    torch.testing.assert_close(out[..., 96:], last(images))


@torch.no_grad()
def test_views_without_a_time_axis_are_one_frame():
    model, images = _tiny(), _images()[:, :1]
    torch.testing.assert_close(model(images[:, 0]), model(images)[:, 0], rtol=0, atol=0)


@pytest.mark.parametrize("size", [(30, 48), (32, 40)])
def test_size_not_multiple_of_patch_raises(size):
    with pytest.raises(ValueError, match=f"{size[0]}x{size[1]}.*patch size 16"):
        _tiny()(_images(h=size[0], w=size[1]))


def test_bad_layout_and_dtype_raise():
    with pytest.raises(ValueError, match=r"\(B, T, V, 3, H, W\)"):
        _tiny()(torch.rand(3, 3, 32, 48))
    with pytest.raises(ValueError, match=r"\(B, T, V, 3, H, W\)"):
        _tiny()(torch.rand(2, 2, 4, 32, 48))
    with pytest.raises(ValueError, match="float"):
        _tiny()((_images() * 255).to(torch.uint8))


@torch.no_grad()
def test_time_is_block_causal():
    model = _tiny()
    images = _images(t=2)
    base = model(images)
    later = images.clone()
    later[:, 1] = torch.rand_like(later[:, 1])
    torch.testing.assert_close(model(later)[:, 0], base[:, 0], rtol=0, atol=1e-6)
    earlier = images.clone()
    earlier[:, 0] = torch.rand_like(earlier[:, 0])
    assert (model(earlier)[:, 1] - base[:, 1]).abs().max() > 1e-3


@torch.no_grad()
def test_without_causal_mask_future_leaks():
    model = _tiny(causal_time=False)
    images = _images(t=2)
    later = images.clone()
    later[:, 1] = torch.rand_like(later[:, 1])
    assert (model(later)[:, 0] - model(images)[:, 0]).abs().max() > 1e-3


@torch.no_grad()
def test_cross_view_mixes_views():
    model = _tiny()
    images = _images(t=1, v=3)
    base = model(images)
    changed = images.clone()
    changed[:, :, 0] = torch.rand_like(changed[:, :, 0])
    out = model(changed)
    assert (out[:, :, 1] - base[:, :, 1]).abs().max() > 1e-3
    assert (out[:, :, 2] - base[:, :, 2]).abs().max() > 1e-3


@torch.no_grad()
def test_bf16_autocast_runs_close_to_fp32():
    model = _tiny()
    images = _images()
    ref = model(images)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(images)
    assert out.shape == ref.shape
    assert (out.float() - ref).abs().max() < 0.1 * ref.abs().max()


def test_position_ids_reserve_origin_for_special_tokens():
    ids = mrope_position_ids(num_frames=2, grid_h=2, grid_w=3, num_special=13, device=torch.device("cpu"))
    assert ids.shape == (3, 2, 13 + 6)
    assert ids[:, 1, :13].tolist() == [[1] * 13, [0] * 13, [0] * 13]
    # Patch (i, j) of frame t sits at (t, i + 1, j + 1), row-major.
    assert ids[:, 1, 13 + 5].tolist() == [1, 2, 3]
    assert ids[:, 0, 13].tolist() == [0, 1, 1]


def test_block_causal_mask_pattern():
    mask = block_causal_mask(num_frames=3, tokens_per_frame=2, device=torch.device("cpu"))
    expected = torch.tensor([[1, 0, 0], [1, 1, 0], [1, 1, 1]], dtype=torch.bool).repeat_interleave(2, 0)
    assert torch.equal(mask, expected.repeat_interleave(2, 1))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"rope_sections": (4, 4, 4)}, "rope_sections"),
        ({"num_heads": 3}, "do not divide embed_dim 32"),
        ({"feature_layers": [2]}, "feature layer 2"),
        ({"feature_layers": []}, "at least one"),
    ],
)
def test_config_rejects_inconsistent_sizes(overrides, message):
    with pytest.raises(ValueError, match=message):
        DVGT2Config(**{**vars(DVGT2Config.preset("tiny")), **overrides})


def test_unknown_preset_raises():
    with pytest.raises(ValueError, match="unknown preset 'huge'"):
        DVGT2Config.preset("huge")
