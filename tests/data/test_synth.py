"""The synthetic generator writes a valid nuScenes-format set that the reader round-trips."""

from __future__ import annotations

import hashlib
import json
from itertools import pairwise

import cv2
import numpy as np
import pytest

from vlga.conventions.horizon import LEFT, RIGHT, STRAIGHT
from vlga.conventions.rig import CAMERAS, LIDAR
from vlga.data.ego import neighbour_samples, waypoints
from vlga.data.geometry import invert_pose, transform_points
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.sample import SampleConfig
from vlga.data.synth import SynthConfig, generate
from vlga.data.synth.cache import demo_root
from vlga.data.synth.world import KINDS
from vlga.data.synth.writer import scene_scenario
from vlga.data.tables import REQUIRED_TABLES, NuScenesTables
from vlga.data.targets import driving_command


def test_tables_splits_and_files(tiny_synth):
    t = NuScenesTables(tiny_synth, "v1.0-mini")
    assert {s["name"] for s in t.split_scenes("train")} == {"synth-0000", "synth-0001"}
    assert [s["name"] for s in t.split_scenes("val")] == ["synth-0002"]
    for table in REQUIRED_TABLES + ("attribute", "visibility", "map"):
        assert (tiny_synth / "v1.0-mini" / f"{table}.json").exists()
    scene = t.split_scenes("val")[0]
    samples = t.scene_samples(scene)
    assert len(samples) == 5 and all(b["timestamp"] - a["timestamp"] == 500_000 for a, b in pairwise(samples))
    key = t.keyframe_data(samples[0], LIDAR)
    assert key["filename"].startswith("samples/LIDAR_TOP/") and key["filename"].endswith(".pcd.bin")
    sweeps = t.previous_sweeps(key, 10)
    assert len(sweeps) == 3 and all(s["filename"].startswith("sweeps/LIDAR_TOP/") for s in sweeps)
    for cam in CAMERAS:
        img = cv2.imread(str(t.path(t.keyframe_data(samples[0], cam))))
        assert img.shape == (56, 100, 3)


def test_reader_recovers_world_boxes_and_ego(tiny_synth):
    config = SynthConfig(num_scenes=3, keyframes_per_scene=5, val_scenes=1, image_hw=(56, 100))
    t = NuScenesTables(tiny_synth, "v1.0-mini")
    builder = nuscenes_builder(t, SampleConfig(image_hw=(56, 100), num_sweeps=0))
    scene = t.split_scenes("all")[1]
    world = scene_scenario(config, 1)
    sample = t.scene_samples(scene)[2]
    lidar_to_global = t.frame(t.keyframe_data(sample, LIDAR)).sensor_to_global
    ego_xy, _ = world.ego_pose(np.array([1.0]))
    np.testing.assert_allclose(
        t.frame(t.keyframe_data(sample, LIDAR)).ego_to_global[:2, 3], ego_xy[0], atol=1e-6
    )
    arrays = builder.build(sample["token"]).arrays
    centres, sizes, _ = world.agent_boxes(1.0)
    got = transform_points(lidar_to_global, arrays["gt_boxes"][:, :3].astype(np.float64))
    for box, centre_global in zip(arrays["gt_boxes"], got):
        match = np.argmin(np.linalg.norm(centres - centre_global, axis=1))
        np.testing.assert_allclose(centre_global, centres[match], atol=1e-3)
        np.testing.assert_allclose(box[3:6], sizes[match], atol=1e-5)


def test_camera_and_lidar_see_the_same_boxes(tiny_synth):
    t = NuScenesTables(tiny_synth, "v1.0-mini")
    hw = (56, 100)
    builder = nuscenes_builder(t, SampleConfig(image_hw=hw, num_sweeps=0))
    agree = total = ground_ok = ground_total = 0
    for scene in t.split_scenes("all"):
        sample = t.scene_samples(scene)[1]
        a = builder.build(sample["token"]).arrays
        to_global = t.frame(t.keyframe_data(sample, LIDAR)).sensor_to_global
        for v, cam in enumerate(CAMERAS):
            lo, hi = a["pointmap_offsets"][v], a["pointmap_offsets"][v + 1]
            z_global = transform_points(to_global, a["pointmap_xyz"][lo:hi].astype(np.float64))[:, 2]
            rgb = cv2.imread(str(t.path(t.keyframe_data(sample, cam))))[:, :, ::-1].reshape(-1, 3).astype(int)
            colour = rgb[a["pointmap_index"][lo:hi]]
            # Box surfaces are saturated (blue/orange/red/yellow); road and grass are grey or green-grey.
            saturated = colour.max(1) - colour.min(1) > 60
            on_box = z_global > 0.3
            agree += int((saturated & on_box).sum())
            total += int(on_box.sum())
            ground_ok += int((~saturated[~on_box]).sum())
            ground_total += int((~on_box).sum())
    assert total > 50 and agree / total > 0.8
    assert ground_ok / ground_total > 0.9


def test_generator_is_deterministic(tmp_path):
    config = SynthConfig(
        num_scenes=2,
        keyframes_per_scene=2,
        val_scenes=1,
        image_hw=(28, 50),
        lidar_beams=4,
        lidar_azimuths=50,
        pre_sweeps=1,
    )
    a, b = generate(tmp_path / "a", config), generate(tmp_path / "b", config)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())

    def digest(root):
        return [hashlib.sha256((root / f).read_bytes()).hexdigest() for f in files]

    assert digest(a) == digest(b)
    other = generate(tmp_path / "c", SynthConfig(**{**config.__dict__, "seed": 1}))
    assert json.loads((other / "v1.0-mini" / "ego_pose.json").read_text()) != json.loads(
        (a / "v1.0-mini" / "ego_pose.json").read_text()
    )
    with pytest.raises(FileExistsError):
        generate(tmp_path / "a", config)


def test_scenes_cover_every_command_and_stop_behind_obstacle(tmp_path):
    config = SynthConfig(
        num_scenes=5,
        keyframes_per_scene=14,
        val_scenes=1,
        image_hw=(14, 25),
        lidar_beams=2,
        lidar_azimuths=20,
        pre_sweeps=0,
    )
    root = generate(tmp_path, config)
    t = NuScenesTables(root, "v1.0-mini")
    commands = set()
    for scene in t.split_scenes("all"):
        for sample in t.scene_samples(scene):
            g2l = invert_pose(t.frame(t.keyframe_data(sample, LIDAR)).sensor_to_global)
            traj, mask = waypoints(t, neighbour_samples(t, sample, 6, "next"), g2l)
            commands.add(driving_command(traj, mask))
    assert commands == {LEFT, RIGHT, STRAIGHT}
    stop = scene_scenario(config, KINDS.index("stop"))
    s_end = stop.ego.s_at(np.array([6.5, 100.0]))
    obstacle_rear = stop.agents[0].s0_m - stop.agents[0].size_wlh[1] / 2
    assert s_end[0] == pytest.approx(s_end[1]) and 0 < obstacle_rear - s_end[1] < 10


def test_demo_cache_generates_once_atomically(tmp_path, monkeypatch):
    monkeypatch.setenv("VLGA_CACHE", str(tmp_path))
    config = SynthConfig(
        num_scenes=2,
        keyframes_per_scene=2,
        val_scenes=1,
        image_hw=(14, 25),
        lidar_beams=2,
        lidar_azimuths=10,
        pre_sweeps=0,
    )
    first = demo_root(config)
    assert first.parent == tmp_path / "datasets" and (first / "v1.0-mini" / "scene.json").exists()
    stamp = (first / "v1.0-mini" / "scene.json").stat().st_mtime_ns
    assert demo_root(config) == first
    assert (first / "v1.0-mini" / "scene.json").stat().st_mtime_ns == stamp
    assert [p.name for p in first.parent.iterdir()] == [first.name]  # no temporary directory left


def test_stopped_car_stays_for_the_scene_and_drives_on_after_it():
    config = SynthConfig(keyframes_per_scene=20)
    stop = scene_scenario(config, KINDS.index("stop"))
    car = stop.agents[0]
    duration = (config.keyframes_per_scene - 1) * 0.5
    during = car.s_at(np.linspace(-1.0, duration + 1.0, 50))
    assert np.all(during == car.s0_m)  # every sweep, camera and annotation of the scene sees it parked
    ramp = stop.ego.v0_mps / car.depart_accel_mps2
    t = np.array([duration + 1.0 + ramp + 1.0, duration + 1.0 + ramp + 3.0])
    moved = car.s_at(t)
    assert (moved[1] - moved[0]) / 2.0 == pytest.approx(stop.ego.v0_mps)
    assert moved[0] - car.s0_m == pytest.approx(0.5 * car.depart_accel_mps2 * ramp**2 + stop.ego.v0_mps)
