import math

import pytest
import torch

from vlga.heads.pointmap_loss import depth_in_range, pointmap_loss, pool_targets


def softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_loss_matches_an_independent_per_pixel_sum_with_masked_pixels_and_the_floor():
    pred = torch.tensor([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [5.0, -1.0, 2.0], [9.0, 9.0, 9.0]])
    gt = torch.tensor([[1.5, 2.0, 2.0], [0.0, 0.0, 0.0], [4.0, 1.0, 2.5], [0.0, 0.0, 0.0]])
    conf = torch.tensor([0.3, -40.0, 2.0, 1.0])  # -40: softplus ≈ 0, b rests on the floor
    valid = torch.tensor([True, True, True, False])
    floor = 0.05
    expected = []
    for i in range(3):
        b = softplus(conf[i].item()) + floor
        l1 = sum(abs(pred[i, k].item() - gt[i, k].item()) for k in range(3))
        expected.append(l1 / b + math.log(b))
    assert expected[1] == pytest.approx(math.log(floor), abs=1e-6)
    got = pointmap_loss(pred, conf, gt, valid, floor)
    assert got.item() == pytest.approx(sum(expected) / 3, rel=1e-5)


def test_floor_bounds_the_loss_below_for_a_perfect_fit():
    x = torch.zeros(5, 3)
    loss = pointmap_loss(x, torch.full((5,), -100.0), x, torch.ones(5, dtype=torch.bool), 0.01)
    assert loss.item() == pytest.approx(math.log(0.01), abs=1e-5)


def test_all_invalid_gives_zero_with_a_graph():
    pred = torch.randn(2, 4, 3, requires_grad=True)
    loss = pointmap_loss(
        pred, torch.zeros(2, 4), torch.randn(2, 4, 3), torch.zeros(2, 4, dtype=torch.bool), 0.01
    )
    loss.backward()
    assert loss.item() == 0.0 and pred.grad is not None


def test_pool_targets_averages_only_valid_pixels():
    gt = torch.zeros(1, 1, 2, 4, 3)
    gt[0, 0, 0, 0] = torch.tensor([2.0, 4.0, 6.0])
    gt[0, 0, 1, 1] = torch.tensor([4.0, 8.0, 10.0])
    gt[0, 0, 0, 1] = torch.tensor([100.0, 100.0, 100.0])  # invalid: must not enter the mean
    valid = torch.zeros(1, 1, 2, 4, dtype=torch.bool)
    valid[0, 0, 0, 0] = valid[0, 0, 1, 1] = True
    pooled, pooled_valid = pool_targets(gt, valid, 2)
    assert pooled.shape == (1, 1, 1, 2, 3)
    assert torch.allclose(pooled[0, 0, 0, 0], torch.tensor([3.0, 6.0, 8.0]))
    assert pooled_valid.tolist() == [[[[True, False]]]]


def test_depth_is_camera_z_through_the_inverse_extrinsics():
    # Camera looking along LiDAR +y (forward), mounted 1.5 m forward: camera z = lidar y − 1.5.
    cam_to_lidar = torch.eye(4)
    cam_to_lidar[:3, :3] = torch.tensor([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    cam_to_lidar[1, 3] = 1.5
    pts = torch.tensor([[0.0, 1.9, 0.0], [3.0, 1.6, 0.0], [0.0, 81.0, 2.0], [0.0, 50.0, -1.0]])
    ok = depth_in_range(pts.reshape(1, 1, 1, 4, 3), cam_to_lidar.reshape(1, 1, 4, 4), 0.5, 80.0)
    assert ok.flatten().tolist() == [False, False, True, True]
