"""The shared SampleBuilder on a hand-made source: the contract a third dataset's adapter relies on."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from vlga.conventions.horizon import RIGHT
from vlga.data.classes import CLASS_INDEX
from vlga.data.sample import SampleBuilder
from vlga.data.source import Agents, CameraView, EgoStatus, SourceSample

CAR, PED = CLASS_INDEX["car"], CLASS_INDEX["pedestrian"]
# Camera frame (x right, y down, z forward) -> LIDAR: forward is LIDAR +y, down is LIDAR -z.
LOOK_FORWARD = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0.5], [0, -1, 0, 0], [0, 0, 0, 1]])
LOOK_BACK = np.array([[-1.0, 0, 0, 0], [0, 0, -1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
K_NATIVE = np.array([[100.0, 0, 50], [0, 100.0, 25], [0, 0, 1]])


def box(x, y, yaw=math.pi / 2):
    return [x, y, 0.0, 2.0, 4.0, 1.5, yaw, 0.0, 0.0]


def agents(ids, labels, boxes, visible=None):
    return Agents(np.array(boxes, np.float32).reshape(-1, 9), np.array(labels, np.int64),
                  np.array(ids, np.int64), np.ones(len(ids), bool) if visible is None else np.array(visible))


class OneSample:
    """A source holding one sample whose answers are worked out by hand below."""

    root = Path("/nowhere")

    def read(self, sample_token: str) -> SourceSample:
        future = np.array([[0.5, 2.0], [1.5, 4.0], [3.0, 6.0], [0, 0], [0, 0], [0, 0]], np.float32)
        past = np.array([[0, 0], [0, 0], [0, -4.0], [0, -2.0]], np.float32)
        return SourceSample(
            sample_token=sample_token,
            scene_token="scene",
            cameras=[CameraView(K_NATIVE, (50, 100), LOOK_FORWARD, "front.png"),
                     CameraView(K_NATIVE, (50, 100), LOOK_BACK, "back.png")],
            # 10 m in front of the forward camera, and a point hidden behind it on the same ray.
            points_lidar=np.array([[1.0, 10.5, -0.5], [2.0, 20.5, -1.0]]),
            ego_future=(future, np.array([True, True, True, False, False, False])),
            ego_past=(past, np.array([False, False, True, True])),
            ego_status=EgoStatus(np.array([0.0, 4.0], np.float32), np.zeros(2, np.float32), 0.1),
            agents=agents([7, 3], [CAR, PED], [box(0, 10), box(-5, -5)]),
            future_agents=[
                # Reordered, a newcomer (9) and an occluded car (5) that must not reach the occupancy.
                agents([3, 9, 7, 5], [PED, CAR, CAR, CAR],
                       [box(-5, -4), box(20, 20), box(0, 12), box(-30, 0)], [True, True, True, False]),
                agents([3], [PED], [box(-5, -3)]),
                None, None, None, None,
            ],
            extras={"flag": np.array(5, np.int64)},
        )


@pytest.fixture(scope="module")
def built():
    return SampleBuilder(OneSample(), (20, 40)).build("tok")


def test_cameras_scale_and_project(built):
    a = built.arrays
    np.testing.assert_allclose(a["intrinsics"][0], [[40, 0, 20], [0, 40, 10], [0, 0, 1]])
    np.testing.assert_array_equal(a["cam_to_lidar"][1], LOOK_BACK.astype(np.float32))
    # Camera coordinates (1, 0.5, 10) -> (u, v) = (40 * 0.1 + 20, 40 * 0.05 + 10) = (24, 12); the back camera
    # sees neither point.
    assert a["pointmap_offsets"].tolist() == [0, 1, 1]
    assert a["pointmap_index"].tolist() == [12 * 40 + 24]
    np.testing.assert_allclose(a["pointmap_xyz"], [[1.0, 10.5, -0.5]])
    assert json.loads(built.meta["image_files"]) == ["front.png", "back.png"]
    assert json.loads(built.meta["image_native_hw"]) == [[50, 100], [50, 100]]


def test_ego_targets_and_extras(built):
    a = built.arrays
    assert int(a["command"]) == RIGHT  # last valid waypoint 3 m to the right
    assert a["ego_yaw_rate"].dtype == np.float32 and float(a["ego_yaw_rate"]) == pytest.approx(0.1)
    assert a["ego_past_mask"].tolist() == [False, False, True, True]
    assert int(a["flag"]) == 5
    assert built.meta["sample_token"] == "tok" and built.meta["scene_token"] == "scene"


def test_current_agents_are_followed_by_id(built):
    a = built.arrays
    assert a["gt_instance"].tolist() == [7, 3] and a["gt_labels"].tolist() == [CAR, PED]
    assert a["gt_fut_boxes_mask"].tolist() == [[True, True], [False, True]] + [[False, False]] * 4
    np.testing.assert_allclose(a["gt_fut_boxes"][0, :, :2], [[0, 12], [-5, -4]])
    np.testing.assert_allclose(a["gt_fut_boxes"][1, 1, :2], [-5, -3])
    assert not a["gt_fut_boxes"][1, 0].any() and not a["gt_fut_boxes"][2:].any()


def test_occupancy_keeps_visible_vehicles_and_marks_missing_frames(built):
    occ = built.arrays["occupancy"]
    assert occ.shape == (6, 200, 200) and (occ[2:] == 255).all()

    def cell(m):
        return round((m + 50) / 0.5)

    # Step 0: car 7 at (0, 12), length 4 along y, width 2 -> x in [-1, 1], y in [10, 14]; newcomer 9 at
    # (20, 20) -> x in [19, 21], y in [18, 22]. The pedestrian and the occluded car are left out.
    expected = np.zeros((200, 200), np.uint8)
    expected[cell(10) : cell(14) + 1, cell(-1) : cell(1) + 1] = 1
    expected[cell(18) : cell(22) + 1, cell(19) : cell(21) + 1] = 1
    np.testing.assert_array_equal(occ[0], expected)
    assert not occ[1].any()  # only the pedestrian is left at step 1
