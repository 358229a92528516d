"""Bad input fails with a one-line DataError naming the file or field."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from nuscenes_minimal import MiniDataset

from vlga.data.dataset import NuScenesDataset
from vlga.data.errors import DataError, DataFileNotFoundError
from vlga.data.lidar import load_lidar_points
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.sample import SampleConfig
from vlga.data.tables import NuScenesTables


@pytest.fixture()
def mini(tmp_path):
    data = MiniDataset(tmp_path, lambda t: (0.0, 2.0 * t, math.pi / 2), num_keyframes=2)
    data.write()
    return data


def one_line(exc: pytest.ExceptionInfo) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_missing_table(mini):
    (mini.root / "v1.0-mini" / "ego_pose.json").unlink()
    with pytest.raises(DataFileNotFoundError) as exc:
        NuScenesTables(mini.root, "v1.0-mini")
    assert "ego_pose.json" in one_line(exc)


def test_missing_version_directory(mini):
    with pytest.raises(DataFileNotFoundError) as exc:
        NuScenesTables(mini.root, "v1.0-trainval")
    assert "v1.0-trainval" in one_line(exc)


def test_record_missing_a_field(mini):
    path = mini.root / "v1.0-mini" / "sample.json"
    rows = json.loads(path.read_text())
    del rows[1]["timestamp"]
    path.write_text(json.dumps(rows))
    with pytest.raises(DataError) as exc:
        NuScenesTables(mini.root, "v1.0-mini")
    assert "sample.json" in one_line(exc) and "timestamp" in str(exc.value)


def test_missing_lidar_file(mini):
    (mini.root / mini.lidar[0]["filename"]).unlink()
    with pytest.raises(DataFileNotFoundError) as exc:
        nuscenes_builder(NuScenesTables(mini.root, "v1.0-mini"), SampleConfig(num_sweeps=0)).build("sample0")
    assert mini.lidar[0]["filename"] in one_line(exc)


def test_truncated_pcd_bin(tmp_path):
    path = tmp_path / "x.pcd.bin"
    np.arange(12, dtype=np.float32).tofile(path)  # 2.4 points
    with pytest.raises(DataError) as exc:
        load_lidar_points(path)
    assert "x.pcd.bin" in one_line(exc) and "truncated" in str(exc.value)


def test_sample_without_lidar(mini):
    path = mini.root / "v1.0-mini" / "sample_data.json"
    rows = [r for r in json.loads(path.read_text()) if not r["filename"].startswith("samples/LIDAR_TOP/0")]
    path.write_text(json.dumps(rows))
    with pytest.raises(DataError) as exc:
        nuscenes_builder(NuScenesTables(mini.root, "v1.0-mini"), SampleConfig()).build("sample0")
    assert "sample0" in one_line(exc) and "LIDAR_TOP" in str(exc.value)


def test_dangling_token(mini):
    path = mini.root / "v1.0-mini" / "sample_data.json"
    rows = json.loads(path.read_text())
    rows[0]["ego_pose_token"] = "nope"
    path.write_text(json.dumps(rows))
    with pytest.raises(DataError) as exc:
        nuscenes_builder(NuScenesTables(mini.root, "v1.0-mini"), SampleConfig()).build("sample0")
    assert "ego_pose.json" in one_line(exc) and "nope" in str(exc.value)


def _dataset(mini, tmp_path):
    return NuScenesDataset(
        mini.root,
        "v1.0-mini",
        "train",
        SampleConfig(image_hw=(40, 50), num_sweeps=0),
        cache_root=tmp_path / "cache",
    )


def test_missing_image(mini, tmp_path):
    (mini.root / "samples" / "CAM_BACK" / "0.jpg").unlink()
    with pytest.raises(DataFileNotFoundError) as exc:
        _dataset(mini, tmp_path)[0]
    assert "CAM_BACK/0.jpg" in one_line(exc)


def test_wrong_image_size(mini, tmp_path):
    cv2.imwrite(str(mini.root / "samples" / "CAM_FRONT" / "0.jpg"), np.zeros((60, 100, 3), np.uint8))
    with pytest.raises(DataError) as exc:
        _dataset(mini, tmp_path)[0]
    assert "CAM_FRONT/0.jpg" in one_line(exc) and "100x60" in str(exc.value)


def test_unknown_split(mini):
    with pytest.raises(DataError) as exc:
        NuScenesTables(mini.root, "v1.0-mini").split_scenes("test")
    assert "test" in one_line(exc)
