"""Transform chains on hand-built geometry: a point at a known 3D position lands at a known pixel."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nuscenes_minimal import FRONT_CAM_QUAT, MiniDataset

from vlga.data.geometry import invert_pose, make_pose, quat_to_rot, rot_to_quat, yaw_of
from vlga.data.lidar import accumulate_sweeps
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.pointmap import densify_pointmap, project_pointmap
from vlga.data.sample import SampleConfig
from vlga.data.tables import NuScenesTables


def test_quaternion_matches_hand_written_matrices():
    expected = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0]], float)
    np.testing.assert_allclose(quat_to_rot(np.array(FRONT_CAM_QUAT)), expected, atol=1e-12)
    c, s = math.cos(0.3), math.sin(0.3)
    np.testing.assert_allclose(
        quat_to_rot(np.array([math.cos(0.15), 0, 0, math.sin(0.15)])),
        [[c, -s, 0], [s, c, 0], [0, 0, 1]],
        atol=1e-12,
    )
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(5, 4)):
        q = q / np.linalg.norm(q) * np.sign(q[0])
        np.testing.assert_allclose(rot_to_quat(quat_to_rot(q)), q, atol=1e-9)
    assert yaw_of(quat_to_rot(np.array([math.cos(1.0), 0, 0, math.sin(1.0)]))) == pytest.approx(2.0)


def test_pose_inverse_round_trip():
    pose = make_pose([0.9, 0.1, -0.3, 0.2], [1.0, -2.0, 3.0])
    np.testing.assert_allclose(invert_pose(pose) @ pose, np.eye(4), atol=1e-12)


def test_projection_pixel_depth_filter_and_nearest_wins():
    k = np.array([[100.0, 0, 50], [0, 100.0, 40], [0, 0, 1]])
    points = np.array(
        [
            [1.0, 1.0, 10.0],  # -> u = 60, v = 50
            [2.0, 2.0, 20.0],  # same ray, farther: loses
            [0.0, 0.0, 0.3],  # closer than 0.5 m: dropped
            [0.0, 0.0, 81.0],  # beyond 80 m: dropped
            [0.0, 0.0, -5.0],  # behind the camera
            [10.0, 0.0, 10.0],  # u = 150: outside the 100 px width
        ]
    )
    sparse = project_pointmap(points, np.eye(4), k, (80, 100))
    assert sparse.flat_index.tolist() == [50 * 100 + 60]
    np.testing.assert_allclose(sparse.xyz_lidar, [[1.0, 1.0, 10.0]])
    dense, valid = densify_pointmap(sparse.flat_index, sparse.xyz_lidar, (80, 100))
    assert valid.sum() == 1 and valid[50, 60]
    np.testing.assert_allclose(dense[50, 60], [1, 1, 10])
    assert not dense[~valid].any()


@pytest.fixture()
def moving_ego_dataset(tmp_path):
    # Ego heads north (yaw 90 deg) at 20 m/s from (10, 5): LIDAR_TOP axes are then the global axes.
    data = MiniDataset(
        tmp_path,
        lambda t: (10.0, 5.0 + 20.0 * t, math.pi / 2),
        num_keyframes=3,
        sweeps_per_keyframe=1,
        camera_delay_s=0.1,
    )
    key, sweep = data.lidar[2], data.lidar[1]  # keyframe at t = 0.5 s (ego y = 15), sweep at 0.25 s (y = 10)
    assert key["is_key_frame"] and not sweep["is_key_frame"]
    key_origin, sweep_origin = np.array([10.0, 15.0, 2.0]), np.array([10.0, 10.0, 2.0])
    p_near, p_far, q_sweep = (
        np.array([11.05, 28.0, 0.45]),
        np.array([12.1, 38.0, -0.6]),
        np.array([9.1, 38.0, 1.4]),
    )
    data.write_points(key, np.stack([p_near, p_far]) - key_origin)
    data.write_points(sweep, (q_sweep - sweep_origin)[None])
    data.write()
    return tmp_path


def test_sweeps_are_motion_compensated_into_the_keyframe_lidar(moving_ego_dataset):
    tables = NuScenesTables(moving_ego_dataset, "v1.0-mini")
    # One sweep back: lidar1; lidar0 before it holds only the fixture's placeholder return.
    points = accumulate_sweeps(tables, tables.get("sample_data", "lidar2"), num_sweeps=1)
    expected = np.array([[1.05, 13.0, -1.55], [2.1, 23.0, -2.6], [-0.9, 23.0, -0.6]])
    np.testing.assert_allclose(points, expected, atol=1e-5)
    only_key = accumulate_sweeps(tables, tables.get("sample_data", "lidar2"), num_sweeps=0)
    assert len(only_key) == 2


@pytest.mark.parametrize("train_hw, scale", [((80, 100), 1.0), ((40, 50), 0.5)])
def test_point_lands_at_known_pixel_through_each_cameras_own_ego_pose(moving_ego_dataset, train_hw, scale):
    # Camera fires 0.1 s after the LiDAR: ego at (10, 17), camera centre (10, 18, 1.5) looking north.
    # p_near = (11.05, 28, 0.45) -> camera (1.05, 1.05, 10) -> (u, v) = (60.5, 50.5); the sweep point
    # (9.1, 38, 1.4) -> camera (-0.9, 0.1, 20) -> (45.5, 40.5). Half-size images halve u and v.
    tables = NuScenesTables(moving_ego_dataset, "v1.0-mini")
    sample = nuscenes_builder(tables, SampleConfig(image_hw=train_hw, num_sweeps=10)).build("sample1")
    a = sample.arrays
    lo, hi = a["pointmap_offsets"][0], a["pointmap_offsets"][1]
    dense, valid = densify_pointmap(a["pointmap_index"][lo:hi], a["pointmap_xyz"][lo:hi], train_hw)
    rows, cols = np.nonzero(valid)
    got = {(int(r), int(c)): tuple(np.round(dense[r, c], 4)) for r, c in zip(rows, cols)}

    def pixel(u, v):
        return int(v * scale), int(u * scale)

    assert got == {pixel(60.5, 50.5): (1.05, 13.0, -1.55), pixel(45.5, 40.5): (-0.9, 23.0, -0.6)}
    cam_centre_lidar = np.array([10.0, 18.0, 1.5]) - np.array([10.0, 15.0, 2.0])
    np.testing.assert_allclose(a["cam_to_lidar"][0][:3, 3], cam_centre_lidar, atol=1e-5)
    np.testing.assert_allclose(
        a["intrinsics"][0], [[100 * scale, 0, 50 * scale], [0, 100 * scale, 40 * scale], [0, 0, 1]], atol=1e-5
    )


def test_first_keyframe_without_earlier_sweeps_uses_what_exists(moving_ego_dataset):
    tables = NuScenesTables(moving_ego_dataset, "v1.0-mini")
    first = tables.get("sample_data", "lidar0")
    assert first["prev"] == "" and len(accumulate_sweeps(tables, first, num_sweeps=10)) == 1  # its own point
    sample = nuscenes_builder(tables, SampleConfig(image_hw=(40, 50), num_sweeps=10)).build("sample0")
    assert sample.arrays["pointmap_offsets"].tolist() == [0] * 7
