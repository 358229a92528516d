"""UniDriveVLA's Bench2Drive ego status from vlga batches of a synthetic route, against UniDriveVLA's own
formulas (Bench2Drive/tools/data_converter/bench2drive_converter.py and datasets/bench2drive_dataset.py),
transcribed here from the recorded anno."""

import gzip
import json

import numpy as np
import pytest

from vlga.conventions.ego_status import ego_status_from_batch, ego_status_weight
from vlga.data.bench2drive import Bench2DriveDataset
from vlga.data.bench2drive.synth import SynthRoute, write_synth_route
from vlga.data.collate import collate_samples
from vlga.data.errors import DataError

HW = (18, 32)
STEERS = tuple(round(0.02 * k - 0.3, 3) for k in range(36))


def unidrivevla_status(anno: dict) -> tuple[np.ndarray, np.ndarray]:
    """The converter's ego fields and the dataset's status / mask, written from UniDriveVLA's source.

    Steer: UniDriveVLA reads the previous frame's expert action; vlga's documented stand-in is the control in
    force at this frame, the anno's own ``steer``.
    """
    ego_vel = np.array([anno["speed"], 0, 0])
    acc = anno["acceleration"]
    ego_accel = np.array([acc[0], -acc[1], acc[2]])
    ego_rotation_rate = -np.array(anno["angular_velocity"])
    status = np.zeros(6)
    status[0] = ego_vel[0]
    status[1:3] = ego_accel[:2]
    status[3:5] = ego_rotation_rate[:2]
    status[5] = anno["steer"]
    limit_vel = 20
    limit_accel = limit_vel / (0.1 * 5)  # split_group's default, which no Bench2Drive config overrides
    mask = np.ones(6)
    if ego_vel[0] > limit_vel:
        mask[0] = 0.0
    if np.linalg.norm(ego_accel[:2]) > limit_accel:
        mask[1:3] = 0.0
    return status, mask


def _route(tmp_path, **kw):
    return write_synth_route(tmp_path, SynthRoute(speed_mps=6.0, yaw_rate_dps=15.0, steer=STEERS,
                                                  gyro_roll_pitch_rps=(0.03, -0.02), **kw))


def _anno_file(folder, frame):
    return folder / "anno" / f"{frame:05d}.json.gz"


def _read(path):
    with gzip.open(path, "rt") as f:
        return json.load(f)


def _write(path, data):
    with gzip.open(path, "wt") as f:
        json.dump(data, f)


@pytest.mark.parametrize("frame", [0, 7, 20])
def test_bench2drive_layout_is_unidrivevlas_status_of_the_frame(tmp_path, frame):
    folder = _route(tmp_path)
    # A forward acceleration too, so every entry of the status carries a value of its own.
    anno = _read(_anno_file(folder, frame))
    anno["acceleration"][0] = 1.25
    _write(_anno_file(folder, frame), anno)
    sample = Bench2DriveDataset(tmp_path, "all", HW)[frame]
    assert sample["sample_token"].endswith(f"/{frame:05d}")
    status = ego_status_from_batch(collate_samples([sample]), "bench2drive")
    expected, mask = unidrivevla_status(anno)
    assert np.all(expected != 0) and mask.all()
    np.testing.assert_allclose(status[0].numpy(), expected, atol=1e-6)
    np.testing.assert_array_equal(ego_status_weight(status, "bench2drive")[0].numpy(), mask)


@pytest.mark.parametrize("speed, accel_xy, fast_kept, accel_kept", [
    (19.9, (39.0, 8.0), True, True),   # norm 39.8: within both limits
    (20.5, (30.0, -27.0), False, False),  # norm 40.4
    (25.0, (1.0, 2.0), False, True),
    (5.0, (-45.0, 0.0), True, False),
])
def test_abnormal_speed_and_acceleration_are_weighted_out_as_unidrivevla_does(
        tmp_path, speed, accel_xy, fast_kept, accel_kept):
    folder = _route(tmp_path)
    anno = _read(_anno_file(folder, 10))
    anno["speed"], anno["acceleration"] = speed, [*accel_xy, 9.81]
    _write(_anno_file(folder, 10), anno)
    batch = collate_samples([Bench2DriveDataset(tmp_path, "all", HW)[10]])
    status = ego_status_from_batch(batch, "bench2drive")
    expected, mask = unidrivevla_status(anno)
    np.testing.assert_allclose(status[0].numpy(), expected, atol=1e-5)
    assert bool(mask[0]) is fast_kept and bool(mask[1]) is accel_kept
    np.testing.assert_array_equal(ego_status_weight(status, "bench2drive")[0].numpy(), mask)


def test_the_yaw_rate_is_the_angular_velocitys_z_and_the_steer_must_be_a_number(tmp_path):
    folder = _route(tmp_path)
    sample = Bench2DriveDataset(tmp_path, "all", HW)[4]
    assert sample["ego_angular_velocity"][2].item() == pytest.approx(sample["ego_yaw_rate"].item())
    assert sample["ego_last_steer"].item() == pytest.approx(STEERS[4])
    anno = _read(_anno_file(folder, 4))
    anno["steer"] = "left"
    _write(_anno_file(folder, 4), anno)
    with pytest.raises(DataError, match=r"00004\.json\.gz: field 'steer' must be a number"):
        Bench2DriveDataset(tmp_path, "all", HW)[4]
    del anno["steer"]
    _write(_anno_file(folder, 4), anno)
    with pytest.raises(DataError, match=r"00004\.json\.gz: missing field 'steer'"):
        Bench2DriveDataset(tmp_path, "all", HW)[4]
