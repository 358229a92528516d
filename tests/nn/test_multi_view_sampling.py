"""Multi-view deformable sampling against a per-point bilinear loop written from the op's definition."""

from __future__ import annotations

import torch

from vlga.nn.multi_view_sampling import project_to_views, sample_views


def bilinear(feature: torch.Tensor, u: float, v: float) -> torch.Tensor:
    """feature (C, h, w) at image fractions (u, v): pixel centres at (i + 0.5) / size, zero outside the map."""
    c, h, w = feature.shape
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = int(torch.floor(torch.tensor(x))), int(torch.floor(torch.tensor(y)))
    out = torch.zeros(c, dtype=feature.dtype)
    for yi, wy in ((y0, 1 - (y - y0)), (y0 + 1, y - y0)):
        for xi, wx in ((x0, 1 - (x - x0)), (x0 + 1, x - x0)):
            if 0 <= yi < h and 0 <= xi < w:
                out += wy * wx * feature[:, yi, xi]
    return out


def test_weighted_samples_over_views_levels_and_points_match_a_loop():
    g = torch.Generator().manual_seed(0)
    b, v, levels, groups, c, n, k = 2, 3, 2, 2, 3, 4, 5
    maps = torch.randn(b, v, levels, groups * c, 5, 7, generator=g, dtype=torch.float64)
    uv = torch.rand(b, v, n, k, 2, generator=g, dtype=torch.float64) * 1.4 - 0.2  # some points outside
    weights = torch.rand(b, n, v, levels, k, groups, generator=g, dtype=torch.float64)
    got = sample_views(maps, uv, weights)
    expected = torch.zeros(b, n, groups, c, dtype=torch.float64)
    for bi in range(b):
        for ni in range(n):
            for vi in range(v):
                for ki in range(k):
                    u_, v_ = uv[bi, vi, ni, ki].tolist()
                    if not (0 < u_ < 1 and 0 < v_ < 1):
                        continue  # outside the open image rectangle: dropped for this view
                    for li in range(levels):
                        s = bilinear(maps[bi, vi, li], u_, v_).reshape(groups, c)
                        expected[bi, ni] += weights[bi, ni, vi, li, ki][:, None] * s
    torch.testing.assert_close(got, expected)
    assert ((uv <= 0) | (uv >= 1)).any()


def test_projection_divides_by_clamped_depth_and_image_size():
    projection = torch.eye(4).expand(1, 1, 4, 4)
    points = torch.tensor([[[[4.0, 2.0, 2.0], [1.0, 1.0, -3.0]]]])
    uv = project_to_views(points, projection, torch.tensor([[[8.0, 4.0]]]))
    torch.testing.assert_close(uv[0, 0, 0], torch.tensor([[0.25, 0.25], [1.0 / 1e-5 / 8, 1.0 / 1e-5 / 4]]))
