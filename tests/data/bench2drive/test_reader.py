"""Bench2Drive reader on synthetic routes whose targets are known in closed form."""

import gzip
import json
import math

import numpy as np
import pytest
import torch

from vlga.conventions.rig import CAMERAS
from vlga.data.bench2drive import Bench2DriveDataset
from vlga.data.bench2drive.boxes import detection_class
from vlga.data.bench2drive.commands import b2d_command_index, three_way_command
from vlga.data.bench2drive.rig import B2D_CAMERAS
from vlga.data.bench2drive.synth import LEAD_CAR_ID, PEDESTRIAN_ID, SynthRoute, write_synth_route
from vlga.data.classes import CLASS_INDEX
from vlga.data.errors import DataError
from vlga.data.targets import driving_command

HW = (18, 32)
LIDAR_BEHIND_EGO_M = 0.39
LIDAR_HEIGHT_M = 1.84


def _dataset(tmp_path, **route):
    write_synth_route(tmp_path, SynthRoute(**route))
    return Bench2DriveDataset(tmp_path, "all", HW)


def test_straight_constant_speed_gives_known_waypoints_status_and_command(tmp_path):
    sample = _dataset(tmp_path, speed_mps=5.0)[5]
    # 5 m/s straight ahead, keyframes every 0.5 s: +2.5 m of y per step, no lateral motion.
    expected_future = np.stack([np.zeros(6), 2.5 * np.arange(1, 7)], axis=1)
    np.testing.assert_allclose(sample["ego_fut_traj"].numpy(), expected_future, atol=1e-5)
    assert sample["ego_fut_mask"].all()
    # Frame 5 has only the -0.5 s keyframe (frame 0) behind it.
    assert sample["ego_past_mask"].tolist() == [False, False, False, True]
    np.testing.assert_allclose(sample["ego_past_traj"][3].numpy(), [0.0, -2.5], atol=1e-5)
    np.testing.assert_allclose(sample["ego_velocity"].numpy(), [0.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(sample["ego_accel"].numpy(), [0.0, 0.0], atol=1e-6)
    assert sample["command"].item() == 2
    assert sample["command_b2d"].item() == 3  # RoadOption LANEFOLLOW (4) -> index 3


def test_future_mask_ends_with_the_route(tmp_path):
    sample = _dataset(tmp_path, num_frames=36)[20]
    # Frames 25, 30, 35 exist; 40, 45, 50 do not.
    assert sample["ego_fut_mask"].tolist() == [True, True, True, False, False, False]
    assert (sample["occupancy"][3:] == 255).all()
    assert (sample["occupancy"][:3] <= 1).all()


@pytest.mark.parametrize("yaw_rate_dps, trajectory_command", [(20.0, 0), (-20.0, 1)])
def test_turning_ego_gives_arc_waypoints_and_the_route_command(tmp_path, yaw_rate_dps, trajectory_command):
    v, w = 5.0, math.radians(yaw_rate_dps)
    sample = _dataset(tmp_path, speed_mps=v, yaw_rate_dps=yaw_rate_dps)[5]
    t = 0.5 * np.arange(1, 7)
    # Ego origin on the circle (forward, right) plus the rotated LiDAR lever arm (0.39 m behind the ego).
    forward = v / w * np.sin(w * t) + LIDAR_BEHIND_EGO_M * (1 - np.cos(w * t))
    right = v / w * (1 - np.cos(w * t)) - LIDAR_BEHIND_EGO_M * np.sin(w * t)
    np.testing.assert_allclose(sample["ego_fut_traj"].numpy(), np.stack([right, forward], 1), atol=1e-4)
    # A curve under LANEFOLLOW: the trajectory rule would call it a turn, the route (and the agent) straight.
    trajectory = sample["ego_fut_traj"].numpy(), sample["ego_fut_mask"].numpy()
    assert driving_command(*trajectory) == trajectory_command
    assert sample["command"].item() == 2
    # CARLA's clockwise yaw rate becomes CCW-positive; centripetal acceleration points into the turn.
    assert sample["ego_yaw_rate"].item() == pytest.approx(-w, abs=1e-6)
    np.testing.assert_allclose(sample["ego_accel"].numpy(), [v * w, 0.0], atol=1e-5)


def test_boxes_in_lidar_frame(tmp_path):
    sample = _dataset(tmp_path, speed_mps=5.0, start_yaw_deg=30.0)[5]
    labels = sample["gt_labels"].tolist()
    assert sorted(labels) == sorted([CLASS_INDEX["car"], CLASS_INDEX["pedestrian"]])  # traffic light dropped
    car = sample["gt_boxes"][labels.index(CLASS_INDEX["car"])].numpy()
    # 10 m ahead of the ego = 10.39 m ahead of the LiDAR; box centre 0.75 m up = 1.09 m below the LiDAR.
    np.testing.assert_allclose(car[:3], [0.0, 10.0 + LIDAR_BEHIND_EGO_M, 0.75 - LIDAR_HEIGHT_M], atol=1e-5)
    np.testing.assert_allclose(car[3:6], [2.0, 4.5, 1.5], atol=1e-6)  # w, l, h from half extents
    assert car[6] == pytest.approx(math.pi / 2, abs=1e-6)  # heading forward = +y
    np.testing.assert_allclose(car[7:], [0.0, 5.0], atol=1e-5)
    walker = sample["gt_boxes"][labels.index(CLASS_INDEX["pedestrian"])].numpy()
    # World yaw 0 with the ego at CARLA yaw 30 deg: 30 deg CCW of forward, i.e. 120 deg from +x.
    assert walker[6] == pytest.approx(math.radians(120.0), abs=1e-5)
    # Standing still, seen from an ego moving at 5 m/s: its displacement-based velocity is 0.
    np.testing.assert_allclose(walker[7:], [0.0, 0.0], atol=1e-4)
    # The lead car keeps pace, so at +0.5 s it is 2.5 m further along the current frame's y.
    fut = sample["gt_fut_boxes"][0, labels.index(CLASS_INDEX["car"])].numpy()
    assert fut[1] == pytest.approx(12.5 + LIDAR_BEHIND_EGO_M, abs=1e-4)
    assert sample["gt_fut_boxes_mask"].all()


def test_box_range_from_the_recorded_distance_and_future_masks_beyond_it(tmp_path):
    # The lead car is 10 m from the ego's origin (its recorded 'distance') and 10.39 m from the LiDAR: the
    # zoo's range test keeps it at a 10.2 m range. The pedestrian starts 8 m ahead and 3 m right of an ego
    # driving at 8 m/s: hypot(8 - 4k, 3) m away at keyframe +0.5k s (5.0, 3.0, 5.0, 8.5, 12.4, 16.3 m).
    write_synth_route(tmp_path, SynthRoute(speed_mps=8.0, num_frames=31))
    sample = Bench2DriveDataset(tmp_path, "all", HW, max_box_distance_m=10.2)[0]
    ids = sample["gt_instance"].tolist()
    assert sorted(ids) == [LEAD_CAR_ID, PEDESTRIAN_ID]
    assert sample["gt_fut_boxes_mask"][:, ids.index(PEDESTRIAN_ID)].tolist() == [True] * 4 + [False] * 2
    assert sample["gt_fut_boxes_mask"][:, ids.index(LEAD_CAR_ID)].all()


def test_walker_speed_over_the_last_recorded_frame_along_its_heading(tmp_path):
    # From rest at 1 m/s^2 along CARLA +x (its heading): over 0.9..1.0 s it covers 0.095 m, 0.95 m/s; the
    # 0.5 s keyframe gap would give 0.75 m/s.
    sample = _dataset(tmp_path, speed_mps=5.0, start_yaw_deg=30.0, pedestrian_accel_mps2=1.0)[10]
    walker = sample["gt_boxes"][sample["gt_instance"].tolist().index(PEDESTRIAN_ID)].numpy()
    # World +x with the ego at CARLA yaw 30 deg is 120 deg from the LiDAR's +x (see the test above).
    heading = np.array([math.cos(math.radians(120.0)), math.sin(math.radians(120.0))])
    np.testing.assert_allclose(walker[7:], 0.95 * heading, atol=1e-4)


def test_zoo_class_set_where_nuscenes_has_the_class():
    def cls(kind, type_id="", base_type=None):
        extra = {"base_type": base_type} if base_type else {}
        return detection_class({"class": kind, "type_id": type_id, **extra})
    assert cls("traffic_sign", "static.prop.warningconstruction") == "traffic_cone"
    assert cls("traffic_sign", "static.prop.trafficwarning") == "traffic_cone"
    assert cls("traffic_sign", "static.prop.constructioncone") == "traffic_cone"
    assert cls("traffic_sign", "traffic.stop") is None
    assert cls("traffic_light", "traffic.traffic_light") is None
    assert cls("vehicle", "vehicle.ford.ambulance", "van") == "car" and cls("walker") == "pedestrian"
    assert cls("vehicle", "vehicle.mitsubishi.fusorosa", "bus") == "bus"  # nuScenes class, kept


def test_calibration_and_pointmap(tmp_path):
    sample = _dataset(tmp_path)[5]
    k_native = B2D_CAMERAS["CAM_FRONT"].intrinsics()  # synth native size is 64 x 36 with the same fov
    f_native = 64 / (2 * math.tan(math.radians(35.0)))
    k = sample["intrinsics"][0].numpy()
    assert k[0, 0] == pytest.approx(f_native * HW[1] / 64, rel=1e-5)
    assert k[1, 2] == pytest.approx(36 / 2 * HW[0] / 36, rel=1e-5)
    assert k_native[0, 2] == 800.0
    # CAM_FRONT: camera z (forward) -> LIDAR y, camera y (down) -> -z; 0.8 m ahead of the ego is
    # 1.19 m ahead of the LiDAR.
    np.testing.assert_allclose(sample["cam_to_lidar"][0].numpy(),
                               [[1, 0, 0, 0], [0, 0, 1, 1.19], [0, -1, 0, -0.24], [0, 0, 0, 1]], atol=1e-6)
    valid = sample["pointmap_valid"][0]
    assert valid.sum() > 0
    wall = sample["pointmap"][0][valid]
    # Nearest point wins: where the wall (12.39 m ahead of the LiDAR) is visible it hides nothing nearer.
    on_wall = wall[:, 1] > 12.0
    np.testing.assert_allclose(wall[on_wall, 1].numpy(), 12.0 + LIDAR_BEHIND_EGO_M, atol=1e-5)
    assert (sample["pointmap"][0][~valid] == 0).all()
    assert tuple(CAMERAS) == tuple(B2D_CAMERAS)


def test_images_are_rgb_at_model_size(tmp_path):
    images = _dataset(tmp_path)[5]["images"]
    assert images.shape == (6, 3, *HW) and images.dtype == torch.uint8
    # The synthetic pattern's green channel is 40 * camera index (BGR on disk, RGB here).
    assert abs(int(images[3, 1].float().mean()) - 120) <= 3


OFFICIAL_SPLIT = "bench2drive_base_train_val_split.json"


def test_official_split_file_lists_val_and_train_is_every_other_route(tmp_path):
    # The base release's layout: <root>/v1/<Scenario_Town_Route_Weather>/, the zoo's val-only split file.
    names = [f"v1/Accident_Town03_Route{i}_Weather{i}" for i in range(3)]
    for name in names:
        write_synth_route(tmp_path, SynthRoute(name=name, num_frames=6))
    (tmp_path / OFFICIAL_SPLIT).write_text(json.dumps({"val": [names[1] + "/"]}))
    train = Bench2DriveDataset(tmp_path, "train", HW, split_file=OFFICIAL_SPLIT)
    val = Bench2DriveDataset(tmp_path, "val", HW, split_file=str(tmp_path / OFFICIAL_SPLIT))
    assert train.routes == [names[0], names[2]] and val.routes == [names[1]]
    with pytest.raises(DataError) as err:
        Bench2DriveDataset(tmp_path, "test", HW, split_file=OFFICIAL_SPLIT)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{tmp_path / OFFICIAL_SPLIT}: no split 'test' (has: val")


def test_split_file_and_errors(tmp_path):
    write_synth_route(tmp_path, SynthRoute())
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"train": ["SynthScenario/Town01_Route0_Weather0"], "val": []}))
    assert len(Bench2DriveDataset(tmp_path, "train", HW, split_file=split)) == 36
    with pytest.raises(DataError, match="no split 'test'"):
        Bench2DriveDataset(tmp_path, "test", HW, split_file=split)
    with pytest.raises(DataError, match="no split file"):
        Bench2DriveDataset(tmp_path, "train", HW)
    anno = tmp_path / "SynthScenario/Town01_Route0_Weather0/anno/00005.json.gz"
    with gzip.open(anno, "rt") as f:
        data = json.load(f)
    del data["sensors"]["LIDAR_TOP"]["world2lidar"]
    with gzip.open(anno, "wt") as f:
        json.dump(data, f)
    with pytest.raises(DataError, match=r"00005\.json\.gz: missing field 'sensors\.LIDAR_TOP\.world2lidar'"):
        Bench2DriveDataset(tmp_path, "all", HW)[5]


def test_command_mappings():
    assert [b2d_command_index(v) for v in (-1, 1, 2, 3, 4, 5, 6)] == [3, 0, 1, 2, 3, 4, 5]
    assert [three_way_command(v) for v in (1, 2, 3, 4, 5, 6)] == [1, 0, 2, 2, 1, 0]
    with pytest.raises(ValueError, match="RoadOption"):
        b2d_command_index(9)


def test_previous_sweeps_are_motion_compensated(tmp_path):
    write_synth_route(tmp_path, SynthRoute(speed_mps=5.0))
    sample = Bench2DriveDataset(tmp_path, "all", HW, lidar_sweeps=1)[5]
    # The wall rides 12 m ahead of the ego; 0.1 s earlier the ego was 0.5 m back, so that sweep's wall sits
    # 11.5 m ahead of the current ego, is nearer, and wins every pixel both walls cover.
    front = sample["pointmap"][0][sample["pointmap_valid"][0]]
    wall = front[front[:, 1] > 11.0]
    np.testing.assert_allclose(wall[:, 1].numpy(), 11.5 + LIDAR_BEHIND_EGO_M, atol=1e-5)
