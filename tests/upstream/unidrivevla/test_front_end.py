"""Properties of the sparse front end that the goldens do not isolate: the aggregation's validity rule, view
order, the loss helpers' gradient window and the ego-status conversion."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from vlga.upstream.unidrivevla.aggregation import DeformableAggregation, lidar_to_image
from vlga.upstream.unidrivevla.config import SparsePerceptionConfig
from vlga.conventions.ego_status import STANDARD_GRAVITY_M_S2, ego_status_from_batch
from vlga.upstream.unidrivevla.front_end import SparseFrontEnd
from vlga.upstream.unidrivevla.keypoints import BoxKeyPoints
from vlga.heads.min_snr_flow import windowed_cumsum

W_PX, H_PX, F_PX = 8, 4, 4.0


def one_camera() -> torch.Tensor:
    """(1, 1, 4, 4) LIDAR_TOP -> pixels for a camera at the origin looking along +y: u = f·x/y + W/2."""
    return torch.tensor([[[[F_PX, W_PX / 2, 0, 0], [0, H_PX / 2, -F_PX, 0], [0, 1, 0, 0], [0, 0, 0, 1]]]])


def aggregate(center_x: float, maps: torch.Tensor) -> torch.Tensor:
    torch.manual_seed(0)
    agg = DeformableAggregation(8, 2, 1, 1, BoxKeyPoints(8, [[0.0, 0.0, 0.0]], 0), 0.0).eval()
    anchor = torch.zeros(1, 1, 11)
    anchor[..., 0], anchor[..., 1], anchor[..., 7] = center_x, 10.0, 1.0
    feature, embed = torch.randn(1, 1, 8), torch.randn(1, 1, 8)
    with torch.no_grad():
        return agg(feature, anchor, embed, maps, one_camera(), torch.tensor([[[W_PX, H_PX]]], dtype=torch.float32))


def test_a_point_just_outside_the_image_samples_nothing_though_grid_sample_would():
    maps = torch.randn(1, 1, 1, 8, H_PX, W_PX)
    x_out = (W_PX + 0.25 - W_PX / 2) * 10.0 / F_PX  # a quarter pixel beyond the right border
    grid = torch.tensor([[[[2 * (W_PX + 0.25) / W_PX - 1, 0.0]]]])
    assert F.grid_sample(maps[0, :, 0], grid, align_corners=False).abs().sum() > 0
    torch.testing.assert_close(aggregate(x_out, maps), aggregate(x_out, torch.zeros_like(maps)))
    assert not torch.allclose(aggregate(0.0, maps), aggregate(0.0, torch.zeros_like(maps)))


def test_tokens_do_not_depend_on_the_order_of_the_non_front_views():
    c = SparsePerceptionConfig(num_det=6, num_map=2, num_occ=4, map_points=3)
    torch.manual_seed(0)
    fe = SparseFrontEnd(c, 16).eval()
    with torch.no_grad():
        for p in fe.parameters():  # off the zero-initialised aggregation weights, so views are weighted unequally
            p.add_(0.1 * torch.randn_like(p))
    levels = torch.randn(1, 6, c.num_levels, 24, c.vision_dim)
    yaw = torch.arange(6) * (torch.pi / 3)
    cam = torch.zeros(6, 4, 4)
    cam[:, 0, 0], cam[:, 1, 0], cam[:, 0, 2], cam[:, 1, 2] = yaw.cos(), yaw.sin(), -yaw.sin(), yaw.cos()
    cam[:, 2, 1], cam[:, 2, 3], cam[:, 3, 3] = -1.0, 1.6, 1.0
    k = torch.tensor([[20.0, 0.0, 48.0], [0.0, 20.0, 32.0], [0.0, 0.0, 1.0]]).expand(6, 3, 3)
    proj = lidar_to_image(k, cam)[None]
    wh = torch.tensor([96.0, 64.0]).expand(1, 6, 2)
    order = [0, 3, 5, 1, 2, 4]  # the ego instance reads view 0, which stays first
    with torch.no_grad():
        a, _ = fe.encode(levels, (4, 6), 2, proj, wh)
        b, _ = fe.encode(levels[:, order], (4, 6), 2, proj[:, order], wh)
        c_, _ = fe.encode(levels[:, [1, 0, 2, 3, 4, 5]], (4, 6), 2, proj[:, [1, 0, 2, 3, 4, 5]], wh)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    assert not torch.allclose(a, c_, atol=1e-3)  # swapping the front view does change the ego token


def test_waypoint_gradient_reaches_only_the_last_window_of_deltas():
    deltas = torch.randn(1, 6, 2, dtype=torch.float64, requires_grad=True)
    torch.testing.assert_close(windowed_cumsum(deltas, 3), deltas.cumsum(1))
    jac = torch.autograd.functional.jacobian(lambda d: windowed_cumsum(d, 3)[0, :, 0], deltas)[:, 0, :, 0]
    expected = torch.tensor([[1.0 if k - 3 < j <= k else 0.0 for j in range(6)] for k in range(6)],
                            dtype=torch.float64)
    torch.testing.assert_close(jac, expected)


def test_ego_status_is_on_ego_axes_with_level_driving_filled_in():
    # Accelerating forward (LIDAR_TOP +y) reads +x on the ego frame; pushed to the right (LIDAR_TOP +x), -y.
    batch = {"ego_accel": torch.tensor([[0.0, 2.0], [1.5, 0.0]]), "ego_yaw_rate": torch.tensor([0.1, -0.2])}
    status = ego_status_from_batch(batch)
    torch.testing.assert_close(status, torch.tensor([[2.0, 0.0, STANDARD_GRAVITY_M_S2, 0.0, 0.0, 0.1],
                                                     [0.0, -1.5, STANDARD_GRAVITY_M_S2, 0.0, 0.0, -0.2]]))


def test_nine_dims_append_the_velocity_on_ego_axes():
    # The nuScenes converter's entries 7-9 are the CAN velocity on the ego frame: driving forward (LIDAR_TOP +y)
    # at 6 m/s reads v_x = 6; drifting right (LIDAR_TOP +x) reads v_y < 0.
    batch = {"ego_accel": torch.tensor([[0.0, 2.0]]), "ego_yaw_rate": torch.tensor([0.1]),
             "ego_velocity": torch.tensor([[0.5, 6.0]])}
    status = ego_status_from_batch(batch, dims=9)
    torch.testing.assert_close(status, torch.tensor([[2.0, 0.0, STANDARD_GRAVITY_M_S2, 0.0, 0.0, 0.1, 6.0, -0.5, 0.0]]))
    torch.testing.assert_close(ego_status_from_batch(batch, dims=7), status[:, :7])
    with pytest.raises(KeyError, match="ego_velocity"):
        ego_status_from_batch({k: v for k, v in batch.items() if k != "ego_velocity"}, dims=9)
    with pytest.raises(ValueError, match="status_dims is 10"):
        ego_status_from_batch(batch, dims=10)
