"""Routes through the synthetic world: scene ``i`` of ``vlga synth --seed S --keyframes K`` and the ego's path.

Route sets: the held-out routes (what ``vlga drive`` drives by default) are scenes ``HELD_OUT_FIRST``,
``HELD_OUT_FIRST + 1``, ... of the seed, past every scene a set of the demo set's size writes (scene ``i`` is the
same world whatever the set's size), so no split of the demo set, train or val, holds them; the training routes
are scenes 0, 1, ..., the demo set's own train scenes for seed 0 (its val scenes from route 21 on). Another
world (a ``SynthConfig`` with other kinds or layout, e.g. ``configs/positive_control.yaml``'s) holds out the
scenes past its own ``num_scenes``.

A route follows the path the scene's scripted ego takes (its lane, its swerve) for the length it would cruise
in the scene's duration; a route through a stop scene therefore runs on past the stopped car, which drives
on after the scene. Debris never moves: a route through a scene that halts behind it cannot be completed (the
lane stays blocked); a driver that halts there ends blocked, one that drives into it also collides. Points
every ``HOP_M`` (as the leaderboard interpolates routes) carry CARLA RoadOptions: a lane change where the
path moves sideways, lane following elsewhere (the synthetic roads have no junctions). The speed limit is the
scripted ego's cruise speed.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from vlga.data.synth.world import LANE_WIDTH_M, PATH_STEP_M, Scenario
from vlga.data.synth.writer import KEYFRAME_PERIOD_S, SynthConfig, scene_scenario
from vlga.sim.carla_world import Location, RoadOption, Rotation, Transform, carla_xy, carla_yaw_deg, gnss

HOP_M = 1.0
#: Sideways slope (m per m) above which a route point is part of a lane change.
LANE_CHANGE_SLOPE = 0.05
#: The leaderboard's AutonomousAgent keeps one route point per this many metres, plus option changes.
PLAN_SAMPLE_M = 50.0


#: The first scene of the held-out routes: the demo set has scenes 0 .. HELD_OUT_FIRST - 1 (train and val).
HELD_OUT_FIRST = SynthConfig().num_scenes


def route_scenes(routes: int, training: bool = False, world: SynthConfig = SynthConfig()) -> range:
    """The scene indices of ``routes`` routes: the held-out ones (past every scene of ``world``, the demo set
    by default: from ``HELD_OUT_FIRST``) or, with ``training``, the world's own scenes from 0."""
    start = 0 if training else world.num_scenes
    return range(start, start + routes)


def route_set_label(scenes: range, seed: int, training: bool, world: SynthConfig = SynthConfig()) -> str:
    """What a run's routes are, in words, for its output and results file."""
    names = f"synth-{scenes[0]:04d} .. synth-{scenes[-1]:04d} of seed {seed}"
    train = world.num_scenes - world.val_scenes
    demo = world.kinds == SynthConfig().kinds
    which = "the demo set" if demo else f"the world of kinds {', '.join(world.kinds)}"
    if training:
        return (f"TRAINING ROUTES ({names}): {which}'s own scenes (it trains on synth-0000 .. "
                f"synth-{train - 1:04d} of seed {world.seed}); not a held-out score")
    sized = "a demo-sized set" if demo else which
    return f"held-out routes ({names}): no split of {sized} ({world.num_scenes} scenes) holds them"


@dataclass(frozen=True)
class SimRoute:
    """One route: its scene, and (N,) arc length, (N, 2) world xy, heading, lateral road offset, options;
    ``world``: the SynthConfig the scene is generated from (its LiDAR is the dataset's)."""

    index: int
    seed: int
    scenario: Scenario
    s_m: np.ndarray
    xy: np.ndarray
    heading_rad: np.ndarray
    d_m: np.ndarray
    options: tuple[RoadOption, ...]
    world: SynthConfig = SynthConfig()

    @property
    def route_id(self) -> str:
        return f"RouteScenario_{self.index}_rep0"

    @property
    def scenario_name(self) -> str:
        return f"{self.scenario.kind}_{self.index}"

    @property
    def save_name(self) -> str:
        """Folder of the route's outputs (the leaderboard's ``<route>_<town>_<scenario>``)."""
        return f"{self.route_id}_synth_{self.scenario_name}"

    @property
    def speed_limit_mps(self) -> float:
        return self.scenario.ego.v0_mps

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.xy, axis=0), axis=1).sum())

    @property
    def forward(self) -> np.ndarray:
        """(N, 2) unit heading of each route point."""
        return np.stack([np.cos(self.heading_rad), np.sin(self.heading_rad)], axis=-1)


def make_route(index: int, seed: int, keyframes: int, world: SynthConfig = SynthConfig()) -> SimRoute:
    """Route ``index`` of seed ``seed``: the scene ``vlga synth`` writes as synth-<index> with these settings,
    in ``world``'s kinds and layout (the demo set's by default)."""
    if keyframes < 2:
        raise ValueError(f"keyframes must be at least 2, got {keyframes}")
    config = dataclasses.replace(world, keyframes_per_scene=keyframes, seed=seed)
    scenario = scene_scenario(config, index)
    start_m = float(scenario.ego.s_at(np.array(0.0)))
    end_m = start_m + scenario.ego.v0_mps * (keyframes - 1) * KEYFRAME_PERIOD_S
    # Points every HOP_M along the path itself (longer than the road where the path swerves).
    fine = np.linspace(start_m, end_m, int(np.ceil((end_m - start_m) / PATH_STEP_M)) * 4 + 1)
    fine_xy, _ = scenario.road.pose(fine, scenario.ego.d_at(fine)[0])
    travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fine_xy, axis=0), axis=1))])
    s = np.interp(np.append(np.arange(0.0, travelled[-1], HOP_M), travelled[-1]), travelled, fine)
    d, slope = scenario.ego.d_at(s)
    xy, heading = scenario.road.pose(s, d)
    options = tuple(
        RoadOption.CHANGELANELEFT if k > LANE_CHANGE_SLOPE else
        RoadOption.CHANGELANERIGHT if k < -LANE_CHANGE_SLOPE else RoadOption.LANEFOLLOW
        for k in slope
    )
    return SimRoute(index, seed, scenario, s, xy, heading + np.arctan(slope), d, options, config)


def lane_index(d_m: np.ndarray) -> np.ndarray:
    """Lateral road offset -> lane (0 the ego's lane, 1 the oncoming lane, -1 the parking strip)."""
    return np.round(np.asarray(d_m) / LANE_WIDTH_M).astype(np.int64)


def global_plan(route: SimRoute) -> tuple[list, list]:
    """The dense route as the leaderboard hands it to ``set_global_plan``: GNSS and world-coordinate lists of
    (point, RoadOption)."""
    world_xy = carla_xy(route.xy)
    gps = [(gnss(p, 0.0), option) for p, option in zip(route.xy, route.options, strict=True)]
    world = [(Transform(Location(float(x), float(y), 0.0), Rotation(yaw=carla_yaw_deg(h))), option)
             for (x, y), h, option in zip(world_xy, route.heading_rad, route.options, strict=True)]
    return gps, world


def plan_sample_ids(points_xy: np.ndarray, options: tuple[RoadOption, ...]) -> list[int]:
    """The route points the leaderboard's ``AutonomousAgent.set_global_plan`` keeps: the first, every lane
    change point, each option change, one after every ``PLAN_SAMPLE_M`` metres, and the last."""
    lane_changes = (RoadOption.CHANGELANELEFT, RoadOption.CHANGELANERIGHT)
    keep, travelled = [], 0.0
    for i, option in enumerate(options):
        previous = options[i - 1] if i else None
        if previous is None or option in lane_changes or (option != previous and previous not in lane_changes):
            keep.append(i)
            travelled = 0.0
        elif travelled > PLAN_SAMPLE_M or i == len(options) - 1:
            keep.append(i)
            travelled = 0.0
        else:
            travelled += float(np.linalg.norm(points_xy[i] - points_xy[i - 1]))
    return keep
