"""The ablation's oracle G: its tokens come from the GT pointmap patches, not from the images."""

import pytest
import torch

from vlga.experts.geometry import GeometryConfig
from vlga.experts.privileged_geometry import POINT_SCALE_M, PrivilegedGeometryExpert


def oracle() -> PrivilegedGeometryExpert:
    return PrivilegedGeometryExpert(GeometryConfig(sees=[], unshuffle=1))


def batch_for(g, b=2):
    batch = g.example_batch(b, torch.Generator().manual_seed(0))
    v, _, h, w = batch["images"].shape[1:]
    gen = torch.Generator().manual_seed(1)
    valid = torch.rand(b, v, h, w, generator=gen) > 0.3
    return {**batch, "pointmap": 30 * torch.randn(b, v, h, w, 3, generator=gen) * valid[..., None],
            "pointmap_valid": valid}


def test_features_encode_each_patch_of_gt_points_and_validity():
    g = oracle()
    batch = batch_for(g)
    p = g.backbone.patch_size
    feats = g.features(batch, batch["images"])
    b, v, h, w = batch["pointmap_valid"].shape
    assert feats.shape == (b, v, h // p, w // p, g.backbone.feature_dim)
    # one patch by hand: pixels row-major, per pixel (x, y, z) / scale then validity
    i, j = 1, 2
    pts = batch["pointmap"][0, 0, i * p:(i + 1) * p, j * p:(j + 1) * p] / POINT_SCALE_M
    ok = batch["pointmap_valid"][0, 0, i * p:(i + 1) * p, j * p:(j + 1) * p].float()
    flat = torch.cat([pts * ok[..., None], ok[..., None]], dim=-1).reshape(-1)
    torch.testing.assert_close(feats[0, 0, i, j], g.point_encoder(flat))


def test_tokens_follow_the_pointmap_not_the_images():
    g = oracle().eval()
    batch = batch_for(g)
    base = g.embed(batch, {}).tokens
    other_images = g.embed({**batch, "images": batch["images"].flip(0)}, {}).tokens
    assert torch.equal(base, other_images)
    moved = g.embed({**batch, "pointmap": batch["pointmap"] + 1.0}, {}).tokens
    assert not torch.allclose(base, moved)


def test_missing_pointmap_names_the_key():
    g = oracle()
    batch = batch_for(g)
    del batch["pointmap_valid"]
    with pytest.raises(KeyError, match="pointmap_valid"):
        g.embed(batch, {})
