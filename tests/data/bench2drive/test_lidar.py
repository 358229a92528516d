"""LiDAR file formats: .npy and .bin read the same points; .laz without laspy names the extra to install."""

import builtins

import numpy as np
import pytest

from vlga.data.bench2drive.lidar import load_b2d_points
from vlga.data.errors import DataError


def test_npy_and_bin_agree(tmp_path):
    pts = np.array([[1.0, 2.0, 3.0, 0.5], [-4.0, 5.0, -6.0, 0.1]], dtype=np.float32)
    np.save(tmp_path / "a.npy", pts)
    pts.astype("<f4").tofile(tmp_path / "a.bin")
    np.testing.assert_array_equal(load_b2d_points(tmp_path / "a.npy"), pts[:, :3])
    np.testing.assert_array_equal(load_b2d_points(tmp_path / "a.bin"), pts[:, :3])


def test_bad_files(tmp_path, monkeypatch):
    np.zeros(5, dtype="<f4").tofile(tmp_path / "bad.bin")
    with pytest.raises(DataError, match="bad.bin: .* not a whole number"):
        load_b2d_points(tmp_path / "bad.bin")
    (tmp_path / "x.laz").write_bytes(b"")
    real_import = builtins.__import__

    def no_laspy(name, *args, **kwargs):
        if name == "laspy":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_laspy)
    with pytest.raises(DataError, match=r"install vlga\[bench2drive\]"):
        load_b2d_points(tmp_path / "x.laz")
