"""The positive-control world (issue #29): unannotated debris decides the path; LiDAR, pointmap and cameras see
it, P's targets never hold it, and the planning collision check counts it only with
``data.collision_categories``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vlga.config import ConfigError, read_yaml
from vlga.conventions.bev import EGO_WIDTH_M, OCC_CELL_M, OCC_LOWER_BOUND_M
from vlga.conventions.rig import LIDAR
from vlga.data.geometry import invert_pose
from vlga.data.nuscenes_source import NuScenesSource, nuscenes_builder
from vlga.data.sample import SampleConfig
from vlga.data.synth import SynthConfig, generate
from vlga.data.synth.render import render_camera, road_polygons
from vlga.data.synth.rig import cameras
from vlga.data.synth.world import CLEARANCE_M, DEBRIS_BRAKE_MPS2, DEBRIS_CATEGORY, DEBRIS_WLH_RANGE_M, \
    EGO_FRONT_M, LANE_WIDTH_M
from vlga.data.synth.writer import KEYFRAME_PERIOD_S, scene_scenario, synth_config
from vlga.data.tables import NuScenesTables

#: Beyond this near side no nudge within the lane keeps CLEARANCE_M (the rule world.py states).
HALT_LINE_M = LANE_WIDTH_M / 2 - EGO_WIDTH_M - CLEARANCE_M
KINDS = ("debris_stop_or_go", "debris_nudge")
WITH_DEBRIS = SampleConfig(image_hw=(32, 64), num_sweeps=3, collision_categories=("movable_object.debris",))


#: The scenes of _config: 20 keyframes.
DURATION_S = 19 * 0.5


def _config(seed: int, **fields) -> SynthConfig:
    return SynthConfig(**{"num_scenes": 2, "keyframes_per_scene": 20, "val_scenes": 1, "image_hw": (64, 114),
                          "pre_sweeps": 0, "kinds": KINDS, "random_layout": True, "seed": seed, **fields})


def _debris(scenario):
    (debris,) = [a for a in scenario.agents if a.category == DEBRIS_CATEGORY]
    return debris


@pytest.mark.parametrize("seed", range(12))
def test_debris_position_decides_going_nudging_or_halting(seed):
    for index in range(len(KINDS)):
        scenario = scene_scenario(_config(seed), index)
        kind, debris, ego = scenario.kind, _debris(scenario), scenario.ego
        assert debris.speed_mps == 0 and debris.depart_t_s is None
        assert all(lo <= v <= hi for v, (lo, hi) in zip(debris.size_wlh, DEBRIS_WLH_RANGE_M, strict=True))
        near_side = debris.d_m + debris.size_wlh[0] / 2
        halt = kind == "debris_stop_or_go" and near_side > HALT_LINE_M
        assert (ego.stop_s_m is not None) == halt
        # Placed by time: braking to a halt 0.5-2 m (front bumper to its rear) behind it would start 3-3.5 s
        # before the scene's last keyframe; a drive-on scene places it alike.
        v0, brake_m = ego.v0_mps, ego.v0_mps**2 / (2 * DEBRIS_BRAKE_MPS2)
        free_m = debris.s0_m - debris.size_wlh[1] / 2 - EGO_FRONT_M - brake_m  # gap + the distance cruised
        assert v0 * (DURATION_S - 3.5) + 0.5 <= free_m <= v0 * (DURATION_S - 3.0) + 2.0
        if halt:  # its front bumper halts 0.5-2 m behind the debris's rear, closer than behind a car (1-5 m)
            gap = debris.s0_m - debris.size_wlh[1] / 2 - (ego.stop_s_m + EGO_FRONT_M)
            assert 0.5 <= gap <= 2.0
            onset_s = (ego.stop_s_m - brake_m) / v0
            assert DURATION_S - 3.5 <= onset_s <= DURATION_S - 3.0
        else:
            shift = max(0.0, near_side + CLEARANCE_M + EGO_WIDTH_M / 2)
            assert ego.swerve_offset_m == pytest.approx(shift)
            # stop_or_go debris is well clear of the ego's path or blocks it: never a nudge
            assert kind == "debris_nudge" or shift == 0.0


def _speed(ego, t_s, dt_s=0.1):
    """Central-difference speed (m/s) of the scripted ego at times ``t_s``."""
    return (ego.s_at(t_s + dt_s) - ego.s_at(t_s - dt_s)) / (2 * dt_s)


def _status_brakes(ego, t_s, dt_s=0.1):
    """Whether the ego status at ``t_s`` shows braking: its acceleration over the neighbouring 10 Hz sweeps
    (as vlga.data.ego computes it) below -0.5 m/s^2."""
    return (ego.s_at(t_s + dt_s) - 2 * ego.s_at(t_s) + ego.s_at(t_s - dt_s)) / dt_s**2 < -0.5


def _check_stop(ego, decel_mps2):
    """The scripted ego cruises at v0 up to the braking point a constant ``decel_mps2`` stop needs (v0^2 / 2a
    metres short of stop_s_m), slows at exactly that rate and then stands at stop_s_m for good."""
    v0 = ego.v0_mps
    onset = (ego.stop_s_m - v0**2 / (2 * decel_mps2)) / v0
    cruise = np.linspace(0.0, onset - 0.11, 50)
    np.testing.assert_allclose(_speed(ego, cruise), v0, rtol=1e-9)
    braking = np.linspace(onset + 0.11, onset + v0 / decel_mps2 - 0.11, 20)
    np.testing.assert_allclose(_speed(ego, braking), v0 - decel_mps2 * (braking - onset), atol=1e-9)
    np.testing.assert_allclose(ego.s_at(onset + v0 / decel_mps2 + np.array([0.0, 0.5, 5.0])), ego.stop_s_m,
                               atol=1e-9)


def test_a_debris_halt_is_a_late_emergency_stop_and_a_parked_cars_is_not():
    """Debris: an emergency stop (5-8 m/s^2), so the ego status shows it for at most 1.7 s (v0 <= 8.5 m/s)
    of the 3 s horizon; the parked car of stop_or_go keeps the 2.5 m/s^2 of every other halt."""
    assert 5.0 <= DEBRIS_BRAKE_MPS2 <= 8.0
    checked = {"debris_stop_or_go": 0, "stop_or_go": 0}
    for seed in range(12):
        for kinds in (KINDS, ("stop_or_go", "nudge")):
            for index in range(2):
                scenario = scene_scenario(_config(seed, kinds=kinds), index)
                if scenario.ego.stop_s_m is None:
                    continue
                debris = scenario.kind == "debris_stop_or_go"
                _check_stop(scenario.ego, DEBRIS_BRAKE_MPS2 if debris else 2.5)
                checked[scenario.kind] += 1
    assert min(checked.values()) >= 3, checked


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A set whose first scene halts behind debris -> (tables, its SynthConfig); scene 1 is the other kind."""
    seed = next(s for s in range(100) if scene_scenario(_config(s), 0).ego.stop_s_m is not None)
    config = _config(seed)
    return NuScenesTables(generate(tmp_path_factory.mktemp("positive_control"), config), "v1.0-mini"), config


def _halt_sample(tables):
    """The keyframe of scene 0 with the debris 10-25 m ahead -> (sample, debris annotation)."""
    scene = tables.split_scenes("all")[0]
    for sample in tables.scene_samples(scene):
        (debris,) = [a for a in tables.annotations(sample) if tables.category_of(a) == DEBRIS_CATEGORY]
        ego = tables.frame(tables.keyframe_data(sample, LIDAR)).ego_to_global[:2, 3]
        if 10.0 < debris["translation"][0] - ego[0] < 25.0:  # straight roads run along global x
            return sample, debris
    raise AssertionError("no keyframe with the debris 10-25 m ahead")


def _inside(points_lidar, debris, global_to_lidar, margin_m=0.05):
    """Points (N, 3) LIDAR frame within the (axis-aligned, yaw 0 on a straight road) debris box."""
    world = points_lidar @ invert_pose(global_to_lidar)[:3, :3].T + invert_pose(global_to_lidar)[:3, 3]
    half = np.array([debris["size"][1], debris["size"][0], debris["size"][2]]) / 2 + margin_m
    return np.all(np.abs(world - debris["translation"]) <= half, axis=1)


def test_debris_is_in_the_lidar_pointmap_and_images_but_in_no_target_of_p(world):
    tables, config = world
    sample, debris = _halt_sample(tables)
    global_to_lidar = invert_pose(tables.frame(tables.keyframe_data(sample, LIDAR)).sensor_to_global)
    raw = NuScenesSource(tables, WITH_DEBRIS).read(sample["token"])
    assert _inside(raw.points_lidar, debris, global_to_lidar).sum() >= 3  # accumulated LiDAR hits it
    arrays = nuscenes_builder(tables, WITH_DEBRIS).build(sample["token"]).arrays
    assert _inside(arrays["pointmap_xyz"], debris, global_to_lidar).any()  # the cameras' GT pointmap holds it
    centre = global_to_lidar[:3, :3] @ debris["translation"] + global_to_lidar[:3, 3]
    # P's boxes now and future: nothing at the debris (the nearest box is a kerb or oncoming car metres away)
    for boxes in (arrays["gt_boxes"], arrays["gt_fut_boxes"].reshape(-1, 9)):
        assert np.all(np.linalg.norm(boxes[:, :2] - centre[:2], axis=1) > 1.0)
    # Occupancy cell of the debris centre at every future step (it stands still; the frame is the current one)
    col, row = np.floor((centre[:2] - OCC_LOWER_BOUND_M) / OCC_CELL_M).astype(int)
    assert np.all(arrays["occupancy"][:, row, col] == 0)  # P's target (UniAD's vehicle set): not there
    assert np.all(arrays["collision_occupancy"][:, row, col] == 1)  # the collision check: there
    changed = arrays["collision_occupancy"] != arrays["occupancy"]
    footprint_cells = debris["size"][0] * debris["size"][1] / OCC_CELL_M**2
    assert footprint_cells * 0.5 <= changed[0].sum() <= (np.sqrt(footprint_cells) + 2) ** 2

    # The front camera draws it: the same view without the debris differs where its centre projects.
    index = int(round((sample["timestamp"] - tables.scene_samples(tables.split_scenes("all")[0])[0]["timestamp"])
                      * 1e-6 / KEYFRAME_PERIOD_S))
    scenario = scene_scenario(config, 0)
    cam = cameras(config.image_hw)[0]
    ego_xy, ego_yaw = scenario.ego_pose(np.array([index * KEYFRAME_PERIOD_S]))
    c, s = np.cos(ego_yaw[0]), np.sin(ego_yaw[0])
    ego = np.array([[c, -s, 0, ego_xy[0, 0]], [s, c, 0, ego_xy[0, 1]], [0, 0, 1, 0], [0, 0, 0, 1]])
    centres, sizes, yaws = scenario.agent_boxes(index * KEYFRAME_PERIOD_S)
    categories = [a.category for a in scenario.agents]
    keep = np.array([cat != DEBRIS_CATEGORY for cat in categories])
    ground = road_polygons(scenario.road)
    args = (ego @ cam.cam_to_ego, cam.k, config.image_hw, ground)
    full = render_camera(*args, centres, sizes, yaws, categories)
    bare = render_camera(*args, centres[keep], sizes[keep], yaws[keep], [c for c, k in zip(categories, keep) if k])
    cam_xyz = invert_pose(ego @ cam.cam_to_ego) @ np.append(debris["translation"], 1.0)
    u, v = (cam.k @ cam_xyz[:3])[:2] / cam_xyz[2]
    assert np.abs(full[int(v), int(u)].astype(int) - bare[int(v), int(u)]).max() > 20


def test_without_the_option_p_targets_are_the_same_and_there_is_no_collision_occupancy(world):
    tables, _ = world
    sample, _ = _halt_sample(tables)
    plain = SampleConfig(image_hw=WITH_DEBRIS.image_hw, num_sweeps=WITH_DEBRIS.num_sweeps)
    without = nuscenes_builder(tables, plain).build(sample["token"]).arrays
    with_option = nuscenes_builder(tables, WITH_DEBRIS).build(sample["token"]).arrays
    assert "collision_occupancy" not in without
    assert set(with_option) - set(without) == {"collision_occupancy"}
    for key in without:
        np.testing.assert_array_equal(with_option[key], without[key], err_msg=key)


def test_collision_categories_refuse_a_detection_category_and_keep_old_configs_keys():
    with pytest.raises(ConfigError, match="data.collision_categories: 'vehicle.car'"):
        SampleConfig(collision_categories=("vehicle.car",))
    assert "collision_categories" not in json.loads(SampleConfig().to_json())  # sets prepared before keep theirs
    assert json.loads(WITH_DEBRIS.to_json())["collision_categories"] == ["movable_object.debris"]


def test_sets_with_the_revised_debris_halt_get_a_new_cache_key_and_the_demo_set_keeps_its_own():
    before = {"num_scenes": 48, "val_scenes": 16, "random_layout": True,
              "kinds": ["debris_stop_or_go", "curve_left", "debris_stop_or_go", "debris_nudge",
                        "debris_stop_or_go", "follow", "debris_stop_or_go", "curve_right"]}
    # The keys the generator gave before debris halts braked at DEBRIS_BRAKE_MPS2 (sets cached under the first
    # brake at 2.5 m/s^2): the overlay's old world gets a new one, the demo set keeps its key.
    assert synth_config(before).key() != "synth-g1-s0-n48x20-400x224-69a5333f"
    # ... and the key the second revision (the late stop, a 1-5 m gap) gave the overlay of that time.
    second = dict(before, kinds=["debris_stop_or_go", "curve_left", "debris_stop_or_go", "debris_nudge",
                                 "debris_stop_or_go", "debris_stop_or_go", "debris_stop_or_go", "follow",
                                 "debris_stop_or_go", "curve_right", "debris_stop_or_go", "debris_nudge",
                                 "debris_stop_or_go", "debris_stop_or_go", "debris_stop_or_go", "debris_stop_or_go"])
    assert synth_config(second).key() != "synth-g1-s0-n48x20-400x224-73484a80"
    assert SynthConfig().key() == "synth-g1-s0-n23x20-400x224-906c762a"


def test_the_overlay_is_the_positive_control_world():
    data = read_yaml("configs/positive_control.yaml")["data"]
    synth = synth_config(data["synth"])
    assert data["collision_categories"] == [DEBRIS_CATEGORY]
    val = [scene_scenario(synth, i) for i in range(synth.num_scenes - synth.val_scenes, synth.num_scenes)]
    assert len(val) * synth.keyframes_per_scene >= 300
    # The 32 val scenes cycle twice through the 16 kinds, 15 of them with debris; several halt behind it for
    # good, others drive on past it.
    assert len(val) == 32 and sum(s.kind.startswith("debris") for s in val) == 30
    assert [s.kind for s in val] == 2 * list(synth.kinds)
    halts = [s for s in val if s.ego.stop_s_m is not None]
    assert len(halts) >= 8 and len(halts) < [s.kind for s in val].count("debris_stop_or_go")
    # The keyframes whose 3 s future holds the halt (the ego still moves and is slower 3 s on) while the ego
    # status does not show it yet: each has its whole future inside the scene, and together they are more
    # than an eighth of the val samples (the 20-keyframe world placed by distance: 23 of 320).
    times = np.arange(synth.keyframes_per_scene) * KEYFRAME_PERIOD_S
    last_full_s = times[-1] - 3.0
    holds = shown = blind = 0
    for scenario in halts:
        ego = scenario.ego
        ahead = (_speed(ego, times) > 0.1) & (_speed(ego, times + 3.0) < ego.v0_mps - 0.1)
        braking = _status_brakes(ego, times)
        assert (times[ahead & ~braking] <= last_full_s + 1e-9).all()
        holds += int(ahead.sum())
        shown += int((ahead & braking).sum())
        blind += int((ahead & ~braking).sum())
    assert blind > len(val) * synth.keyframes_per_scene / 8, blind
    assert shown < holds / 2, (shown, holds)
