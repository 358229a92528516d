"""Ego and agent targets on scenes whose answers are known analytically."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from nuscenes_minimal import MiniDataset

from vlga.conventions.horizon import LEFT, RIGHT, STRAIGHT
from vlga.data.classes import CATEGORY_TO_DETECTION, CLASS_INDEX, DETECTION_CLASSES, OCCUPANCY_CLASSES
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.sample import SampleConfig
from vlga.data.tables import NuScenesTables
from vlga.data.targets import driving_command

CONFIG = SampleConfig(image_hw=(40, 50), num_sweeps=0)


def build(root, token):
    return nuscenes_builder(NuScenesTables(root, "v1.0-mini"), CONFIG).build(token).arrays


@pytest.mark.parametrize(
    "x, expected",
    [
        (2.0, RIGHT),
        (1.999, STRAIGHT),
        (-2.0, LEFT),
        (-1.999, STRAIGHT),
        (0.0, STRAIGHT),
        (7.5, RIGHT),
    ],
)
def test_command_thresholds(x, expected):
    traj = np.array([[0.0, 1.0]] * 5 + [[x, 10.0]])
    assert driving_command(traj, np.ones(6, bool)) == expected


def test_command_uses_last_valid_waypoint():
    traj = np.array([[0.1, 1], [0.5, 2], [3.0, 3], [-9.0, 4], [-9.0, 5], [-9.0, 6]])
    mask = np.array([True, True, True, False, False, False])
    assert driving_command(traj, mask) == RIGHT
    assert driving_command(traj, np.zeros(6, bool)) == STRAIGHT


def test_constant_velocity_straight_ego(tmp_path):
    # Heading 30 deg at 6 m/s: in LIDAR_TOP (y forward) waypoint k is (0, 3k) whatever the global heading.
    yaw, v = math.radians(30), 6.0
    data = MiniDataset(
        tmp_path,
        lambda t: (v * t * math.cos(yaw), v * t * math.sin(yaw), yaw),
        num_keyframes=9,
        sweeps_per_keyframe=1,
    )
    root = data.write()
    a = build(root, "sample2")
    np.testing.assert_allclose(a["ego_fut_traj"], [[0, 3.0 * k] for k in range(1, 7)], atol=1e-4)
    assert a["ego_fut_mask"].all()
    # Past order is -2.0, -1.5, -1.0, -0.5 s; only the last two exist.
    np.testing.assert_allclose(a["ego_past_traj"], [[0, 0], [0, 0], [0, -6.0], [0, -3.0]], atol=1e-4)
    assert a["ego_past_mask"].tolist() == [False, False, True, True]
    assert int(a["command"]) == STRAIGHT
    np.testing.assert_allclose(a["ego_velocity"], [0, v], atol=1e-4)
    np.testing.assert_allclose(a["ego_accel"], [0, 0], atol=1e-3)
    assert float(a["ego_yaw_rate"]) == pytest.approx(0, abs=1e-6)
    tail = build(root, "sample6")
    assert tail["ego_fut_mask"].tolist() == [True, True, False, False, False, False]
    np.testing.assert_allclose(tail["ego_fut_traj"][2:], 0)


def test_right_turn_on_a_circle(tmp_path):
    # Clockwise circle of radius R at speed v, starting at the origin heading +y (global).
    r, v = 20.0, 8.0

    def ego(t):
        theta = v * t / r
        return r - r * math.cos(theta), r * math.sin(theta), math.pi / 2 - theta

    root = MiniDataset(tmp_path, ego, num_keyframes=8, sweeps_per_keyframe=1).write()
    a = build(root, "sample0")
    # LIDAR_TOP sits 0 m from the ego origin in xy, so waypoints follow the circle in the start frame.
    theta = v * 0.5 * np.arange(1, 7) / r
    np.testing.assert_allclose(
        a["ego_fut_traj"], np.stack([r - r * np.cos(theta), r * np.sin(theta)], 1), atol=1e-4
    )
    assert int(a["command"]) == RIGHT
    mid = build(root, "sample3")
    # Central differences over sweeps 0.25 s apart on a circle: |v| shrinks by sinc, yaw rate is exact.
    half_angle = v * 0.25 / r
    np.testing.assert_allclose(
        np.linalg.norm(mid["ego_velocity"]), v * math.sin(half_angle) / half_angle, rtol=1e-4
    )
    assert float(mid["ego_yaw_rate"]) == pytest.approx(-v / r, rel=1e-4)
    assert mid["ego_accel"][0] > 0.9 * v * v / r  # centripetal, towards +x (right)


def test_can_bus_status_is_used_and_rotated_into_lidar_axes(tmp_path):
    data = MiniDataset(tmp_path, lambda t: (0.0, 0.0, 0.0), num_keyframes=2)
    root = data.write()
    (root / "can_bus").mkdir()
    messages = [
        {
            "utime": MiniDataset.us(t),
            "vel": [3.0 + t, 0.5, 0.0],
            "accel": [1.0, -2.0, 9.8],
            "rotation_rate": [0.0, 0.0, 0.25],
            "pos": [0, 0, 0],
            "orientation": [1, 0, 0, 0],
        }
        for t in (0.0, 0.02, 0.04)
    ]
    (root / "can_bus" / "scene-0061_pose.json").write_text(json.dumps(messages))
    a = build(root, "sample0")
    # Ego x (forward) is LIDAR_TOP +y, ego y (left) is LIDAR_TOP -x.
    np.testing.assert_allclose(a["ego_velocity"], [-0.5, 3.0], atol=1e-6)
    np.testing.assert_allclose(a["ego_accel"], [2.0, 1.0], atol=1e-6)
    assert float(a["ego_yaw_rate"]) == pytest.approx(0.25)


def test_agent_boxes_future_boxes_and_occupancy(tmp_path):
    # Ego parked at the origin heading +y: LIDAR_TOP axes equal global axes, origin (0, 0, 2).
    data = MiniDataset(tmp_path, lambda t: (0.0, 0.0, math.pi / 2), num_keyframes=3)
    # A car driving +x at 4 m/s, heading +x; a pedestrian; an animal (no detection class).
    data.add_instance(
        "car", "vehicle.car", [(k, [5.0 + 2.0 * k, 10.0, 0.8], [2.0, 4.0, 1.6], 0.0) for k in range(3)]
    )
    data.add_instance(
        "ped", "human.pedestrian.adult", [(k, [-5.0, -5.0, 0.9], [0.6, 0.6, 1.8], 0.0) for k in range(2)]
    )
    data.add_instance("dog", "animal", [(0, [1.0, 1.0, 0.3], [0.3, 0.6, 0.5], 0.0)])
    data.add_instance(
        "hidden", "vehicle.car", [(1, [-20.0, 20.0, 0.8], [2.0, 4.0, 1.6], 0.0)], visibility="1"
    )
    a = build(data.write(), "sample0")
    assert a["gt_labels"].tolist() == [CLASS_INDEX["car"], CLASS_INDEX["pedestrian"]]
    np.testing.assert_allclose(a["gt_boxes"][0], [5, 10, -1.2, 2, 4, 1.6, 0, 4, 0], atol=1e-5)
    assert a["gt_instance"].tolist() == [0, 1]
    assert a["gt_fut_boxes_mask"].tolist() == [[True, True], [True, False]] + [[False, False]] * 4
    np.testing.assert_allclose(a["gt_fut_boxes"][1, 0, :2], [9, 10], atol=1e-5)
    occ = a["occupancy"]
    assert (occ[2:] == 255).all() and set(np.unique(occ[:2])) <= {0, 1}
    # Future step 1: car centred (7, 10), length 4 along x, width 2 -> cells of x in [5, 9], y in [9, 11].
    expected = np.zeros((200, 200), np.uint8)

    def col(x_m):
        return round((x_m + 50) / 0.5)

    expected[col(9.0) : col(11.0) + 1, col(5.0) : col(9.0) + 1] = 1
    np.testing.assert_array_equal(occ[0], expected)  # pedestrian and hidden car are not rasterised
    assert occ[1].sum() > 0 and occ[1][:, : col(0)].sum() == 0


def test_class_tables():
    assert len(DETECTION_CLASSES) == 10 and set(CATEGORY_TO_DETECTION.values()) == set(DETECTION_CLASSES)
    assert CATEGORY_TO_DETECTION["vehicle.bus.bendy"] == CATEGORY_TO_DETECTION["vehicle.bus.rigid"] == "bus"
    assert set(OCCUPANCY_CLASSES) == {
        "car",
        "truck",
        "construction_vehicle",
        "bus",
        "trailer",
        "motorcycle",
        "bicycle",
    }
