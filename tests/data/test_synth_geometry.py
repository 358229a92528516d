"""The opt-in geometry-sensitive world: its scenes' right paths follow from metric layout, checked from the
written nuScenes tables (straight roads run along global x, so a box's y is its lateral road offset)."""

from __future__ import annotations

import dataclasses
import json
from itertools import combinations

import numpy as np
import pytest

from vlga.conventions.bev import EGO_WIDTH_M
from vlga.conventions.rig import LIDAR
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.sample import SampleConfig
from vlga.data.synth import SynthConfig, generate
from vlga.data.synth.world import (
    CLEARANCE_M,
    EGO_FRONT_M,
    LANE_WIDTH_M,
    METRIC_KINDS,
    STOP_GAP_RANGE_M,
)
from vlga.data.synth.writer import _Tables, scene_scenario
from vlga.data.tables import NuScenesTables

CAR_WLH = np.array([1.9, 4.5, 1.6])
SCALE = (0.5, 2.0)
#: stop and nudge once, stop_or_go three times (it halts in some, drives on in others).
KINDS = ("stop_or_go", "nudge", "stop_or_go", "stop", "stop_or_go")
OBSTACLE = {"stop": "stopped_car", "nudge": "parked_car", "stop_or_go": "parked_car"}
#: The near side beyond which the ego cannot keep CLEARANCE_M without leaving its lane, by the rule stated
#: in world.py: its left side may go up to the lane's left edge.
HALT_LINE_M = LANE_WIDTH_M / 2 - EGO_WIDTH_M - CLEARANCE_M


def _config(seed: int, **fields) -> SynthConfig:
    return SynthConfig(**{"num_scenes": len(KINDS), "keyframes_per_scene": 20, "val_scenes": 1,
                          "image_hw": (14, 25), "lidar_beams": 8, "lidar_azimuths": 100, "pre_sweeps": 0,
                          "kinds": KINDS, "obstacle_scale": SCALE, "random_layout": True, "seed": seed, **fields})


def _outcome(scenario) -> str:
    ego = scenario.ego
    return "halt" if ego.stop_s_m is not None else "nudge" if ego.swerve_offset_m > 0 else "go"


def _outcomes(seed: int) -> dict[str, set[str]]:
    scenes = [scene_scenario(_config(seed), i) for i in range(len(KINDS))]
    return {kind: {_outcome(s) for s in scenes if s.kind == kind} for kind in METRIC_KINDS}


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """The first seed whose stop_or_go scenes both halt and drive on, and whose nudge scene nudges -> (tables,
    seed)."""
    seed = next(s for s in range(200) if _outcomes(s) == {"nudge": {"nudge"}, "stop_or_go": {"halt", "go"}})
    root = generate(tmp_path_factory.mktemp("geometry"), _config(seed))
    return NuScenesTables(root, "v1.0-mini"), seed


def _scenes(world):
    """Per scene: (kind, ego track (T, 3) x, y, yaw at every LiDAR reading, obstacle boxes (K, 6) xyz wlh)."""
    tables, seed = world
    for scene in tables.split_scenes("all"):
        kind = scene["description"].removeprefix("synthetic ")
        samples = tables.scene_samples(scene)
        last = tables.keyframe_data(samples[-1], LIDAR)
        readings = [last, *tables.previous_sweeps(last, 1000)][::-1]
        poses = [tables.frame(r).ego_to_global for r in readings]
        track = np.array([[p[0, 3], p[1, 3], np.arctan2(p[1, 0], p[0, 0])] for p in poses])
        instance = _Tables(seed).token(scene["name"], "instance", OBSTACLE[kind])
        boxes = np.array([[*a["translation"], *a["size"]] for s in samples
                          for a in tables.annotations(s) if a["instance_token"] == instance])
        yield kind, track, boxes


def _alongside(track, box):
    """The ego poses (origin) level with the box along the road, and the box's near (left) side y."""
    x, y, w, length = box[0], box[1], box[3], box[4]
    level = (track[:, 0] > x - length / 2 - EGO_FRONT_M) & (track[:, 0] < x + length / 2)
    return track[level], y + w / 2


def test_obstacles_are_scaled_cars_standing_still(world):
    factors = []
    for _, _, boxes in _scenes(world):
        assert len(boxes) > 0 and np.ptp(boxes[:, :3], axis=0).max() < 1e-9  # annotated, never moving
        factor = boxes[0, 3:6] / CAR_WLH
        np.testing.assert_allclose(factor, factor[0], rtol=1e-9)  # all three dimensions scale together
        assert SCALE[0] <= factor[0] <= SCALE[1]
        factors.append(factor[0])
    assert np.ptp(factors) > 0.3


def test_nudge_keeps_the_clearance_from_the_parked_cars_near_side(world):
    for kind, track, boxes in _scenes(world):
        if kind != "nudge":
            continue
        level, near_side = _alongside(track, boxes[0])
        assert len(level) > 3 and near_side > -EGO_WIDTH_M / 2 - CLEARANCE_M  # this scene's car intrudes
        # Level with the car the ego drives straight, its right side exactly CLEARANCE_M from the car's
        # near side, its left side still in its lane.
        np.testing.assert_allclose(level[:, 1] - EGO_WIDTH_M / 2 - near_side, CLEARANCE_M, atol=1e-6)
        np.testing.assert_allclose(level[:, 2], 0.0, atol=1e-9)
        assert np.all(level[:, 1] + EGO_WIDTH_M / 2 <= LANE_WIDTH_M / 2 + 1e-9)


def test_stop_or_go_halts_exactly_when_the_lane_leaves_no_room_to_keep_the_clearance(world):
    outcomes = set()
    for kind, track, boxes in _scenes(world):
        if kind != "stop_or_go":
            continue
        level, near_side = _alongside(track, boxes[0])
        halted = bool(np.abs(track[-10:, 0] - track[-1, 0]).max() < 1e-9)  # the last second without moving
        assert halted == (near_side > HALT_LINE_M)
        if halted:
            gap = boxes[0, 0] - boxes[0, 4] / 2 - (track[-1, 0] + EGO_FRONT_M)  # front bumper to the car's rear
            assert STOP_GAP_RANGE_M[0] <= gap <= STOP_GAP_RANGE_M[1]
            assert len(level) == 0  # it never drew level with the car
        else:
            assert len(level) > 3 and track[-1, 0] > boxes[0, 0] + boxes[0, 4] / 2  # it drove past
            clearance = level[:, 1] - EGO_WIDTH_M / 2 - near_side
            assert clearance.min() >= CLEARANCE_M - 1e-6
        outcomes.add(halted)
    assert outcomes == {True, False}


def test_stop_halts_a_random_gap_behind_the_scaled_car(world):
    stops = [(track, boxes) for kind, track, boxes in _scenes(world) if kind == "stop"]
    for track, boxes in stops:
        assert np.abs(track[-10:, 0] - track[-1, 0]).max() < 1e-9
        gap = boxes[0, 0] - boxes[0, 4] / 2 - (track[-1, 0] + EGO_FRONT_M)
        assert STOP_GAP_RANGE_M[0] <= gap <= STOP_GAP_RANGE_M[1]
    assert len(stops) == 1


def test_no_two_boxes_overlap_and_the_reader_recovers_them(world):
    tables, seed = world
    for scene in tables.split_scenes("all"):
        for sample in tables.scene_samples(scene)[::4]:
            boxes = np.array([[*a["translation"][:2], *a["size"][:2]] for a in tables.annotations(sample)])
            for a, b in combinations(boxes, 2):  # straight road: boxes are axis-aligned, width along y
                apart_x = abs(a[0] - b[0]) >= (a[3] + b[3]) / 2
                apart_y = abs(a[1] - b[1]) >= (a[2] + b[2]) / 2
                assert apart_x or apart_y, (scene["name"], a, b)
    # The devkit-style reader turns a stop_or_go scene's tables back into the world's boxes, its car included
    # (at the keyframe where the LiDAR sees the car best).
    index = (KINDS.index("stop_or_go") - seed) % len(KINDS)
    scene = tables.split_scenes("all")[index]
    instance = _Tables(seed).token(scene["name"], "instance", OBSTACLE["stop_or_go"])
    points = [max([a["num_lidar_pts"] for a in tables.annotations(s) if a["instance_token"] == instance] or [0])
              for s in tables.scene_samples(scene)]
    k = int(np.argmax(points))
    sample = tables.scene_samples(scene)[k]
    arrays = nuscenes_builder(tables, SampleConfig(image_hw=(14, 25), num_sweeps=0)).build(sample["token"]).arrays
    centres, sizes, _ = scene_scenario(_config(seed), index).agent_boxes(k * 0.5)
    to_global = tables.frame(tables.keyframe_data(sample, LIDAR)).sensor_to_global
    got = arrays["gt_boxes"][:, :3].astype(np.float64) @ to_global[:3, :3].T + to_global[:3, 3]
    matches = []
    for box, centre in zip(arrays["gt_boxes"], got, strict=True):
        matches.append(np.argmin(np.linalg.norm(centres - centre, axis=1)))
        np.testing.assert_allclose(centre, centres[matches[-1]], atol=1e-3)
        np.testing.assert_allclose(box[3:6], sizes[matches[-1]], atol=1e-5)
    assert 0 in matches and len(matches) >= 2


def test_size_does_not_encode_distance_over_many_scenes():
    # Apparent size ~ size / distance: with sizes spread at least as wide as distances and drawn apart from
    # them, a camera alone cannot tell how far the obstacle is.
    rows = []
    for seed in range(60):
        scenario = scene_scenario(_config(seed, kinds=("stop",)), 0)
        car = scenario.agents[0]
        rows.append((car.size_wlh[1] / CAR_WLH[1], car.s0_m))
    factor, distance = np.array(rows).T
    assert factor.min() < 0.6 and factor.max() > 1.9 and np.all((factor >= SCALE[0]) & (factor <= SCALE[1]))
    assert factor.max() / factor.min() > distance.max() / distance.min()
    assert abs(np.corrcoef(factor, distance)[0, 1]) < 0.4


def test_deterministic_per_seed():
    def world_of(seed):
        return [json.dumps(dataclasses.asdict(scene_scenario(_config(seed), i).ego)) +
                json.dumps([dataclasses.asdict(a) for a in scene_scenario(_config(seed), i).agents])
                for i in range(len(KINDS))]

    assert world_of(5) == world_of(5) != world_of(6)
