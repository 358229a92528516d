"""vlga.viz against independent pinhole / BEV arithmetic written here, and the PNG round trip."""

import cv2
import numpy as np
import pytest

from vlga.viz import (
    draw_trajectories,
    render_bev,
    render_panel,
    render_pointmap_bev,
    save_png,
    visualize_sample,
)
from vlga.viz.colors import AGENT_BGR, BACKGROUND_BGR, GT_BGR, PRED_BGR

H, W = 270, 480
FX = FY = 300.0
CX, CY = W / 2, H / 2
CAM_T = np.array([0.0, 1.0, 0.3])  # camera 1 m ahead of and 0.3 m above LIDAR_TOP


def _front_camera():
    """Camera looking along LIDAR +y: cam x = lidar x, cam y = -lidar z, cam z = lidar y."""
    cam_to_lidar = np.eye(4)
    cam_to_lidar[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    cam_to_lidar[:3, 3] = CAM_T
    k = np.array([[FX, 0.0, CX], [0.0, FY, CY], [0.0, 0.0, 1.0]])
    return k, cam_to_lidar


def _hand_projection(x, y, ground_z):
    """u = fx (x - tx) / (y - ty) + cx, v = fy (tz - ground_z) / (y - ty) + cy for the camera above."""
    depth = y - CAM_T[1]
    return FX * (x - CAM_T[0]) / depth + CX, FY * (CAM_T[2] - ground_z) / depth + CY


@pytest.mark.parametrize("ground_z", [-1.84, -1.5])
def test_projected_gt_waypoints_are_green_where_a_pinhole_puts_them(ground_z):
    k, cam_to_lidar = _front_camera()
    gt = np.array([[0.0, 6.0], [0.5, 8.0], [1.0, 10.0], [1.5, 13.0], [2.0, 16.0], [2.5, 20.0]])
    pred = gt + np.array([-3.0, 0.0])
    image = np.zeros((H, W, 3), np.uint8)
    out = draw_trajectories(image, pred, gt, k, cam_to_lidar, ground_z_m=ground_z)
    assert out is not image and not image.any()
    for x, y in gt:
        u, v = _hand_projection(x, y, ground_z)
        assert tuple(out[round(v), round(u)]) == GT_BGR
    for x, y in pred:
        u, v = _hand_projection(x, y, ground_z)
        assert tuple(out[round(v), round(u)]) == PRED_BGR


def test_points_behind_the_camera_are_not_drawn():
    k, cam_to_lidar = _front_camera()
    behind = np.array([[0.0, -5.0], [1.0, -10.0]])
    out = draw_trajectories(np.zeros((H, W, 3), np.uint8), behind, behind, k, cam_to_lidar)
    assert not out.any()


def test_bad_camera_arguments_raise():
    k, cam_to_lidar = _front_camera()
    with pytest.raises(ValueError, match="intrinsics"):
        draw_trajectories(np.zeros((H, W, 3), np.uint8), np.zeros((6, 2)), None, k[:2], cam_to_lidar)
    with pytest.raises(ValueError, match="image"):
        draw_trajectories(np.zeros((H, W), np.uint8), np.zeros((6, 2)), None, k, cam_to_lidar)


def test_bev_places_waypoints_and_rotated_boxes():
    scale, size = 8.0, 640
    centre = size / 2
    gt = np.array([[1.0, 5.0], [2.0, 10.0], [3.0, 15.0], [4.0, 20.0], [5.0, 25.0], [6.0, 30.0]])
    pred = gt * np.array([-1.0, 1.0])
    # length 4 m along yaw = 90 deg, i.e. along +y: x spans 9..11 m, y spans -2..2 m
    box = np.array([[10.0, 0.0, 0.0, 2.0, 4.0, 1.5, np.pi / 2, 0.0, 0.0]])
    out = render_bev(pred, gt, box, scale_px_per_m=scale, size_px=size)
    for x, y in gt:
        assert tuple(out[round(centre - y * scale), round(centre + x * scale)]) == GT_BGR
    for x, y in pred:
        assert tuple(out[round(centre - y * scale), round(centre + x * scale)]) == PRED_BGR
    assert tuple(out[int(centre), int(centre + 9.0 * scale)]) == AGENT_BGR  # long edge at x = 9 m
    assert (
        tuple(out[int(centre - 2.0 * scale), int(centre + 10.0 * scale)]) == AGENT_BGR
    )  # front edge at y = 2 m
    assert (
        tuple(out[int(centre), int(centre + 11.8 * scale)]) == BACKGROUND_BGR
    )  # would be inside if yaw were 0


def test_pointmap_bev_scatters_valid_points_only():
    pointmap = np.zeros((2, 1, 2, 3))
    pointmap[0, 0, 0] = [5.0, 10.0, 0.5]
    pointmap[1, 0, 1] = [-7.0, -3.0, 1.0]
    valid = np.array([[[True, False]], [[False, False]]])
    out = render_pointmap_bev(pointmap, valid, scale_px_per_m=8.0, size_px=640)
    changed = np.argwhere((out != BACKGROUND_BGR).any(axis=-1))
    assert changed.tolist() == [[320 - 80, 320 + 40]]


def test_panel_puts_the_front_camera_top_middle_and_the_bev_on_the_right():
    cameras = np.stack([np.full((H, W, 3), 10 * (i + 1), np.uint8) for i in range(6)])
    bev = np.full((100, 100, 3), 200, np.uint8)
    panel = render_panel(cameras, bev)
    assert panel.shape == (2 * H, 3 * W + 2 * H, 3)
    # rig: FRONT_LEFT(2) FRONT(0) FRONT_RIGHT(1) / BACK_LEFT(4) BACK(3) BACK_RIGHT(5); sample tile centres
    expected = {(0, 0): 2, (0, 1): 0, (0, 2): 1, (1, 0): 4, (1, 1): 3, (1, 2): 5}
    for (row, col), cam in expected.items():
        assert panel[row * H + H // 2, col * W + W // 2, 0] == 10 * (cam + 1)
    assert panel[H, 3 * W + H, 0] == 200


def test_save_png_round_trips(tmp_path):
    image = np.random.default_rng(0).integers(0, 256, (12, 9, 3), dtype=np.uint8)
    path = save_png(tmp_path / "sub" / "x.png", image)
    np.testing.assert_array_equal(cv2.imread(str(path)), image)
    assert [p.name for p in path.parent.iterdir()] == ["x.png"]
    with pytest.raises(ValueError, match="path"):
        save_png(tmp_path / "x.jpg", image)
    with pytest.raises(ValueError, match="image"):
        save_png(tmp_path / "y.png", image.astype(np.float32))


def _synthetic_sample():
    k, cam_to_lidar = _front_camera()
    images = np.zeros((6, 3, H, W), np.uint8)
    images[:, 2] = 60  # blue-ish RGB, so BGR channel 0 = 60
    rng = np.random.default_rng(1)
    pointmap = np.concatenate(
        [rng.uniform(-30, 30, (6, 8, 12, 2)), rng.uniform(-1.8, 2.0, (6, 8, 12, 1))], -1
    )
    return {
        "images": images,
        "intrinsics": np.repeat(k[None], 6, 0).astype(np.float32),
        "cam_to_lidar": np.repeat(cam_to_lidar[None], 6, 0).astype(np.float32),
        "pointmap": pointmap.astype(np.float32),
        "pointmap_valid": rng.random((6, 8, 12)) > 0.3,
        "ego_fut_traj": np.array(
            [[0.1, 2.5], [0.3, 5.0], [0.7, 7.5], [1.2, 10.0], [1.9, 12.5], [2.8, 15.0]], np.float32
        ),
        "ego_fut_mask": np.array([True] * 5 + [False]),
        "gt_boxes": np.array(
            [[4.0, 12.0, 0.0, 1.9, 4.5, 1.6, 1.2, 0.0, 0.0], [0.0, 0.0, 0.0, 1, 1, 1, 0, 0, 0]], np.float32
        ),
        "gt_boxes_mask": np.array([True, False]),
    }


def test_visualize_sample_writes_three_pngs(tmp_path):
    sample = _synthetic_sample()
    pred = sample["ego_fut_traj"] + np.array([0.4, 0.0], np.float32)
    paths = visualize_sample(sample, pred, None, tmp_path)
    assert [p.name for p in paths] == ["cameras.png", "bev.png", "panel.png"]
    panel = cv2.imread(str(paths[2]))
    assert panel.shape == (2 * H, 3 * W + 2 * H, 3)
    # the GT waypoint at +2.5 s exists (mask) and lands green on the front camera, tile top-middle
    x, y = sample["ego_fut_traj"][4]
    u, v = _hand_projection(float(x), float(y), -1.84)
    assert tuple(cv2.imread(str(paths[0]))[round(v), W + round(u)]) == GT_BGR
    with pytest.raises(ValueError, match="pred_traj"):
        visualize_sample(sample, pred[:5], None, tmp_path)
    paths = visualize_sample(sample, pred, sample["pointmap"] * 0.9, tmp_path / "pred")
    assert all(p.exists() for p in paths)
