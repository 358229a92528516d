"""The zoo's box visibility test: corners, occlusion by the depth cameras, and its effect on the targets."""

import math

import cv2
import numpy as np
import pytest

from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive import Bench2DriveDataset
from vlga.data.bench2drive.synth import LEAD_CAR_ID, PEDESTRIAN_ID, SynthRoute, write_synth_route
from vlga.data.bench2drive.visibility import DepthView, box_corners, depth_path, is_visible

#: A 64 x 36 pinhole looking along CARLA world +x from the origin (standard frame: x right, y down, z fwd).
K = np.array([[30.0, 0.0, 32.0], [0.0, 30.0, 18.0], [0.0, 0.0, 1.0]])
WORLD_TO_CAM = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                         [0.0, 0.0, 0.0, 1.0]])


def view(depth_m):
    return DepthView(K, WORLD_TO_CAM, (36, 64), np.full((36, 64), depth_m, dtype=np.float32))


def test_corners_are_the_turned_box():
    corners = box_corners(np.array([10.0, 5.0, 1.0]), np.array([2.0, 1.0, 0.5]), 90.0)
    # Yaw 90 deg: forward is +y, right is -x (CARLA: x forward, y right, yaw clockwise from above).
    assert corners.shape == (8, 3)
    np.testing.assert_allclose(sorted(set(np.round(corners[:, 0], 6))), [9.0, 11.0])
    np.testing.assert_allclose(sorted(set(np.round(corners[:, 1], 6))), [3.0, 7.0])
    np.testing.assert_allclose(sorted(set(np.round(corners[:, 2], 6))), [0.5, 1.5])


def test_occluded_far_or_behind_boxes_are_not_visible():
    ahead = box_corners(np.array([10.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), 0.0)
    assert is_visible(ahead, [view(255.0)])
    assert not is_visible(ahead, [view(5.0)])  # something 5 m away covers the whole image
    assert is_visible(ahead, [view(5.0), view(255.0)])  # one camera is enough
    behind = box_corners(np.array([-10.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), 0.0)
    assert not is_visible(behind, [view(255.0)])
    far = box_corners(np.array([80.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), 0.0)
    assert not is_visible(far, [view(255.0)])  # beyond the 75 m render depth: every corner is outside


def test_a_camera_no_corner_lands_in_is_not_decoded(tmp_path):
    missing = DepthView(K, WORLD_TO_CAM, (36, 64), tmp_path / "never_written.png")
    behind = box_corners(np.array([-10.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), 0.0)
    assert not is_visible(behind, [missing])  # reading the file would raise: it does not exist
    ahead = box_corners(np.array([10.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0]), 0.0)
    with pytest.raises(FileNotFoundError, match="never_written.png: depth image not found"):
        is_visible(ahead, [missing])


@pytest.mark.parametrize("visibility", [True, False])
def test_boxes_the_depth_cameras_do_not_see_are_dropped_now_and_masked_later(tmp_path, visibility):
    route = SynthRoute(speed_mps=5.0)
    folder = write_synth_route(tmp_path, route)
    for frame in (5, 10):  # a wall 2 m in front of every camera at frames 5 and 10
        for cam in CAMERAS:
            path = depth_path(folder, cam, frame)
            cv2.imwrite(str(path), np.full(cv2.imread(str(path)).shape[:2], 2, dtype=np.uint8))
    data = Bench2DriveDataset(tmp_path, "all", (18, 32), box_visibility=visibility)
    hidden_now, hidden_next = data[5], data[0]
    kept = [LEAD_CAR_ID, PEDESTRIAN_ID]
    assert sorted(hidden_now["gt_instance"].tolist()) == ([] if visibility else kept)
    assert sorted(hidden_next["gt_instance"].tolist()) == kept
    # Sample 0's keyframes are frames 5, 10, ...: both actors are hidden at the first two.
    assert hidden_next["gt_fut_boxes_mask"][:, 0].tolist() == [not visibility] * 2 + [True] * 4
    assert math.isfinite(float(hidden_next["gt_boxes"].sum()))
