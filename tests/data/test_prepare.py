"""`vlga prepare`: manifest, checksums, resume, atomic writes, equality with on-the-fly samples, CLI errors."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import torch

from vlga import atomic
from vlga.cli import main as cli_main
from vlga.data import store
from vlga.data.dataset import NuScenesDataset
from vlga.data.errors import DataError
from vlga.data.prepare import main, prepare
from vlga.data.sample import PreparedSample, SampleConfig

CONFIG = SampleConfig(image_hw=(28, 50), num_sweeps=2)


@pytest.fixture(scope="module")
def prepared(tiny_synth, tmp_path_factory):
    out = tmp_path_factory.mktemp("prepared")
    manifest = prepare(tiny_synth, "v1.0-mini", out, workers=2, config=CONFIG, progress=False).manifest
    return out, manifest


def test_manifest_counts_and_checksums(prepared):
    out, manifest = prepared
    assert manifest["counts"] == {"samples": 15, "scenes": 3, "train": 10, "val": 5}
    index = json.loads((out / "index.json").read_text())
    assert len(index) == 15 and {e["split"] for e in index} == {"train", "val"}
    for entry in index:
        data = (out / entry["file"]).read_bytes()
        assert hashlib.sha256(data).hexdigest() == manifest["sha256"][entry["file"]]
    assert not list(out.rglob("*.tmp"))


def test_resume_skips_verified_and_rebuilds_missing(tiny_synth, tmp_path):
    first = prepare(tiny_synth, "v1.0-mini", tmp_path, config=CONFIG, splits=["val"], progress=False)
    assert first.reused == 0
    victim = min((tmp_path / "samples").iterdir())
    victim.unlink()
    min((tmp_path / "samples").iterdir()).write_bytes(b"junk")
    again = prepare(tiny_synth, "v1.0-mini", tmp_path, config=CONFIG, splits=["val"], progress=False)
    assert again.reused == 3 and again.manifest == first.manifest
    other = SampleConfig(image_hw=(28, 50), num_sweeps=1)
    with pytest.raises(DataError, match="another input or config"):
        prepare(tiny_synth, "v1.0-mini", tmp_path, config=other, splits=["val"], progress=False)
    changed = prepare(tiny_synth, "v1.0-mini", tmp_path, config=other, splits=["val"], progress=False,
                      force=True)
    assert changed.reused == 0


def test_prepared_equals_on_the_fly(prepared, tiny_synth, tmp_path):
    out, _ = prepared
    from_disk = NuScenesDataset(None, "v1.0-mini", "val", CONFIG, prepared_dir=out)
    live = NuScenesDataset(tiny_synth, "v1.0-mini", "val", CONFIG, cache_root=tmp_path)
    assert len(from_disk) == len(live) == 5
    a, b = from_disk[3], live[3]
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], torch.Tensor):
            assert torch.equal(a[key], b[key]), key
        else:
            assert a[key] == b[key]
    assert a["pointmap_valid"].any() and a["images"].shape == (6, 3, 28, 50)


def test_corrupt_prepared_file_fails_checksum(prepared, tmp_path):
    out, manifest = prepared
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    name = min(manifest["sha256"])
    data = bytearray((copy / name).read_bytes())
    data[-1] ^= 0xFF
    (copy / name).write_bytes(bytes(data))
    ds = NuScenesDataset(None, "v1.0-mini", "train", CONFIG, prepared_dir=copy)
    idx = [e.file for e in ds.entries].index(name)
    with pytest.raises(DataError, match="checksum") as exc:
        ds[idx]
    assert name in str(exc.value) and "\n" not in str(exc.value)


def test_prepared_config_mismatch(prepared):
    out, _ = prepared
    with pytest.raises(DataError, match="num_sweeps=2"):
        NuScenesDataset(
            None, "v1.0-mini", "val", SampleConfig(image_hw=(28, 50), num_sweeps=5), prepared_dir=out
        )


def test_crash_during_write_leaves_no_file(tmp_path, monkeypatch):
    def crash(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", crash)
    sample = PreparedSample({"x": np.zeros(3, np.float32)}, {"sample_token": "t"})
    with pytest.raises(OSError):
        store.write_sample(tmp_path / "a.safetensors", sample)
    assert list(tmp_path.iterdir()) == []


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    argv = ["prepare", "--root", str(tmp_path / "nowhere"), "--version", "v1.0-mini", "--out", str(tmp_path / "o"),
            "--no-progress"]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "nowhere" in err and "\n" not in err
    (tmp_path / "taken" / "v1.0-mini").mkdir(parents=True)
    assert cli_main(["synth", "--out", str(tmp_path / "taken"), "--scenes", "2"]) == 2
    assert capsys.readouterr().err.startswith("error: ")
    assert cli_main(["synth", "--out", str(tmp_path / "x"), "--scenes", "1"]) == 2


def test_cli_prepare_succeeds(tiny_synth, tmp_path, capsys):
    code = main(
        [
            "--root",
            str(tiny_synth),
            "--version",
            "v1.0-mini",
            "--out",
            str(tmp_path),
            "--image-size",
            "14",
            "25",
            "--num-sweeps",
            "0",
            "--no-progress",
        ]
    )
    assert code == 0 and "prepared 15 samples" in capsys.readouterr().out
    assert json.loads((tmp_path / "manifest.json").read_text())["config"]["image_hw"] == [14, 25]
