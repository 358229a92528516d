"""Synthetic driving world: a road along a curving reference path, a scripted ego and box agents.

Global frame: x east, y north, z up, metres; the ground is the plane z = 0. Road coordinates (s, d):
arc length along the reference path and lateral offset, positive to the left. The ego drives in the
lane centred on d = 0; the oncoming lane is centred on d = +3.5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vlga.conventions.bev import EGO_CENTRE_AHEAD_M, EGO_LENGTH_M, EGO_WIDTH_M
from vlga.conventions.horizon import NUM_FUTURE_STEPS, STEP_S
from vlga.data.synth.rig import LIDAR_TRANSLATION_M

#: The default world's scenario kinds, in the order its scenes cycle through them.
KINDS = ("curve_left", "stop", "curve_right", "swerve", "follow")
#: Opt-in kinds (``SynthConfig.kinds``) whose right path follows from a parked car's metric lateral position.
METRIC_KINDS = ("nudge", "stop_or_go")
#: The positive control's kinds (issue #29): nudge / stop_or_go with unannotated debris instead of the parked
#: car (category DEBRIS_CATEGORY, which no detection class holds; a random shape no annotated class has; it
#: never moves, so a halt behind it is for good). Only LiDAR and cameras see what decides the path.
DEBRIS_KINDS = ("debris_nudge", "debris_stop_or_go")
ALL_KINDS = KINDS + METRIC_KINDS + DEBRIS_KINDS
#: nuScenes' category for objects left on the road, dropped by the 10-class detection benchmark.
DEBRIS_CATEGORY = "movable_object.debris"
#: Ranges (m) of a debris box's width (across the road), length and height, drawn independently: low wide
#: slabs to narrow bollard-like posts. At least 0.5 m wide and tall, so the 16-beam LiDAR hits it.
DEBRIS_WLH_RANGE_M = ((0.5, 2.2), (0.4, 1.6), (0.5, 1.4))
LANE_WIDTH_M = 3.5
PATH_STEP_M = 0.25


@dataclass(frozen=True)
class RoadPath:
    """Reference path sampled every PATH_STEP_M: (S,) arc length, (S, 2) xy, (S,) heading rad."""

    s: np.ndarray
    xy: np.ndarray
    heading: np.ndarray

    @staticmethod
    def from_curvature(length_m: float, curve_start_m: float, curvature_per_m: float) -> RoadPath:
        s = np.arange(0.0, length_m, PATH_STEP_M)
        kappa = np.where(s >= curve_start_m, curvature_per_m, 0.0)
        heading = np.concatenate([[0.0], np.cumsum(kappa[:-1]) * PATH_STEP_M])
        xy = np.concatenate(
            [
                [[0.0, 0.0]],
                np.cumsum(np.stack([np.cos(heading[:-1]), np.sin(heading[:-1])], -1) * PATH_STEP_M, axis=0),
            ]
        )
        return RoadPath(s, xy, heading)

    def pose(self, s_m: np.ndarray, d_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Road coordinates (...,) -> global xy (..., 2) and path heading (...,)."""
        s_m = np.clip(s_m, self.s[0], self.s[-1])
        heading = np.interp(s_m, self.s, self.heading)
        x = np.interp(s_m, self.s, self.xy[:, 0]) - np.sin(heading) * d_m
        y = np.interp(s_m, self.s, self.xy[:, 1]) + np.cos(heading) * d_m
        return np.stack([x, y], -1), heading


@dataclass(frozen=True)
class Agent:
    """A box agent on the road: s(t) = s0 +- speed * t at fixed offset d; heading flipped if oncoming.

    With ``depart_t_s`` it also pulls away at that time, accelerating at ``depart_accel_mps2`` up to
    ``depart_speed_mps`` more than its base speed (a stopped car that drives on).
    """

    name: str
    category: str
    size_wlh: tuple[float, float, float]
    s0_m: float
    d_m: float
    speed_mps: float
    oncoming: bool = False
    depart_t_s: float | None = None
    depart_speed_mps: float = 0.0
    depart_accel_mps2: float = 1.5

    def s_at(self, t_s: np.ndarray) -> np.ndarray:
        direction = -1.0 if self.oncoming else 1.0
        t = np.asarray(t_s, dtype=np.float64)
        travelled = self.speed_mps * t
        if self.depart_t_s is not None:
            ramp_s = self.depart_speed_mps / self.depart_accel_mps2
            tau = np.clip(t - self.depart_t_s, 0.0, ramp_s)
            cruise = np.maximum(t - self.depart_t_s - ramp_s, 0.0)
            travelled = travelled + 0.5 * self.depart_accel_mps2 * tau**2 + self.depart_speed_mps * cruise
        return self.s0_m + direction * travelled


@dataclass(frozen=True)
class Ego:
    """Ego script: speed v0 with an optional stop at ``stop_s_m`` and an optional lateral swerve."""

    v0_mps: float
    stop_s_m: float | None = None
    brake_mps2: float = 2.5
    swerve_center_s_m: float | None = None
    swerve_offset_m: float = LANE_WIDTH_M
    swerve_ramp_m: float = 18.0
    swerve_hold_m: float = 22.0

    def s_at(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=np.float64)
        cruise = self.v0_mps * t
        if self.stop_s_m is None:
            return cruise
        brake_len = self.v0_mps**2 / (2 * self.brake_mps2)
        t_brake = (self.stop_s_m - brake_len) / self.v0_mps
        tau = np.clip(t - t_brake, 0.0, self.v0_mps / self.brake_mps2)
        braking = self.stop_s_m - brake_len + self.v0_mps * tau - 0.5 * self.brake_mps2 * tau**2
        return np.where(t < t_brake, cruise, braking)

    def d_at(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lateral offset (m) and its derivative d'(s) along the swerve: cosine ramps out, hold, back."""
        s = np.asarray(s_m, dtype=np.float64)
        if self.swerve_center_s_m is None:
            return np.zeros_like(s), np.zeros_like(s)
        start = self.swerve_center_s_m - self.swerve_hold_m / 2 - self.swerve_ramp_m
        u = np.clip((s - start) / self.swerve_ramp_m, 0, 1)
        v = np.clip((s - start - self.swerve_ramp_m - self.swerve_hold_m) / self.swerve_ramp_m, 0, 1)
        d = self.swerve_offset_m * 0.5 * ((1 - np.cos(np.pi * u)) - (1 - np.cos(np.pi * v)))
        rising = (u > 0) & (u < 1)
        falling = (v > 0) & (v < 1)
        slope = self.swerve_offset_m * 0.5 * np.pi / self.swerve_ramp_m
        dd = slope * (np.sin(np.pi * u) * rising - np.sin(np.pi * v) * falling)
        return d, dd


@dataclass(frozen=True)
class Scenario:
    """One scene's world: road, ego script, agents."""

    kind: str
    road: RoadPath
    ego: Ego
    agents: tuple[Agent, ...] = field(default_factory=tuple)

    def ego_pose(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Times (T,) -> ego xy (T, 2) and yaw (T,), global frame."""
        s = self.ego.s_at(t_s)
        d, dd = self.ego.d_at(s)
        xy, heading = self.road.pose(s, d)
        return xy, heading + np.arctan(dd)

    def agent_boxes(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Agents at one time -> centres (A, 3), sizes wlh (A, 3), yaws (A,), global frame."""
        if not self.agents:
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
        s = np.array([a.s_at(t_s) for a in self.agents])
        d = np.array([a.d_m for a in self.agents])
        xy, heading = self.road.pose(s, d)
        yaw = heading + np.pi * np.array([a.oncoming for a in self.agents])
        size = np.array([a.size_wlh for a in self.agents])
        centre = np.concatenate([xy, size[:, 2:3] / 2], axis=1)
        return centre, size, yaw


_CAR = (1.9, 4.5, 1.6)
_TRUCK = (2.5, 7.5, 3.0)
_PEDESTRIAN = (0.7, 0.7, 1.75)
_BARRIER = (0.5, 2.0, 1.0)
#: Lateral margin the ego keeps between its side and a parked car's near side (nudge, stop_or_go).
CLEARANCE_M = 0.8
#: The furthest left the ego nudges: its left side then touches its lane's left edge.
MAX_NUDGE_M = LANE_WIDTH_M / 2 - EGO_WIDTH_M / 2
#: The ego's front bumper ahead of its origin (the rear axle): ST-P3's ego box around the rig's LiDAR.
EGO_FRONT_M = LIDAR_TRANSLATION_M[0] + EGO_CENTRE_AHEAD_M + EGO_LENGTH_M / 2
#: The default world halts the ego's origin 6 m behind an obstacle's rear (its front 2.5 m); with
#: ``random_layout`` its front halts a gap drawn from STOP_GAP_RANGE_M behind it.
STOP_GAP_M, STOP_GAP_RANGE_M = 6.0, (1.0, 5.0)
#: A scaled vehicle longer than this is annotated as a truck.
TRUCK_LENGTH_M = 6.0
#: A halt behind debris is an emergency stop, late and hard, where every other halt brakes at Ego's 2.5 m/s^2:
#: it brakes for v0 / 6 = 0.8-1.4 s, so in most keyframes whose 3 s future holds the halt the ego status still
#: cruises and only the scene shows the debris (issue #29: at 2.5 m/s^2 the status announced two thirds).
DEBRIS_BRAKE_MPS2 = 6.0
#: ... and it halts close: the front bumper 0.5-2 m behind the debris, so a plan that misjudges the distance by
#: more than that collides (issue #29: with 1-5 m a planner blind to the distance still stopped short).
DEBRIS_STOP_GAP_RANGE_M = (0.5, 2.0)
#: The debris stands where the emergency stop behind it starts this long (s, drawn) before the scene's last
#: full 3 s horizon: every keyframe before the braking, whose status cannot show it, has its whole future in
#: the scene (issue #29: placed by distance, short scenes cut the futures of the very samples that need the
#: scene, and long ones spend most keyframes far from it or standing behind it).
DEBRIS_BRAKE_LEAD_RANGE_S = (0.0, 0.5)
#: Kinds whose draws changed after sets of them were cached, with their revision: it feeds the cache key of
#: a set that holds them (SynthConfig.key), so none is read stale; every other set keeps its key.
KIND_REVISIONS = {"debris_stop_or_go": 3}


def _scaled(size: tuple[float, float, float], factor: float) -> tuple[float, float, float]:
    return tuple(float(v) for v in np.multiply(size, factor))  # type: ignore[return-value]


def _obstacle_car(rng: np.random.Generator, scale: tuple[float, float] | None) -> tuple[str, tuple]:
    """The obstacle of a stop / nudge / stop_or_go scene -> (category, size wlh): a car, scaled by a factor
    drawn from ``scale`` (all three dimensions) when given."""
    if scale is None:
        return "vehicle.car", _CAR
    size = _scaled(_CAR, float(rng.uniform(*scale)))
    return ("vehicle.truck" if size[1] > TRUCK_LENGTH_M else "vehicle.car"), size


def _either(rng: np.random.Generator, *bands: tuple[float, float]) -> float:
    """One draw: a value uniform in one of ``bands`` ((low, high) each), each band as likely."""
    u = float(rng.uniform(0.0, len(bands)))
    low, high = bands[int(u)]
    return low + (u - int(u)) * (high - low)


def parked_car_response(near_side_m: float) -> tuple[float, bool]:
    """A parked car's near side (lateral offset, m; the ego lane is centred on 0) -> (the ego's leftward
    nudge in m, whether it must halt instead): it keeps CLEARANCE_M, nudging at most MAX_NUDGE_M."""
    shift = max(0.0, near_side_m + CLEARANCE_M + EGO_WIDTH_M / 2)
    return (0.0, True) if shift > MAX_NUDGE_M else (shift, False)


def make_scenario(
    kind: str,
    rng: np.random.Generator,
    duration_s: float,
    obstacle_scale: tuple[float, float] | None = None,
    random_layout: bool = False,
) -> Scenario:
    """A scene of ``kind`` whose right trajectory follows from its 3D layout (lead car, obstacle, curve).

    stop: a car stopped in the ego lane, the ego halts a gap behind its rear; swerve: a parked truck blocks
    the lane, the ego passes in the oncoming lane; nudge: a car parked at the kerb juts into the ego lane, the
    ego shifts left by exactly what keeps CLEARANCE_M from its near side (none when it does not intrude);
    stop_or_go: the car stands either clear of the ego's path (it drives on) or so far into the lane that no
    nudge within the lane keeps CLEARANCE_M (it halts behind it), so its lateral position decides;
    debris_nudge / debris_stop_or_go: the same with a static debris box (DEBRIS_WLH_RANGE_M) in the car's
    place, placed by time: a halt behind it brakes at DEBRIS_BRAKE_MPS2 from DEBRIS_BRAKE_LEAD_RANGE_S before the
    scene's last full horizon to a gap drawn from DEBRIS_STOP_GAP_RANGE_M.
    ``obstacle_scale`` scales those obstacle cars; ``random_layout`` draws the obstacle's distance, the stop
    gap (front bumper to the car's rear), the truck's size and the kerb cars' sizes and offsets. With neither (the default world) the random
    draws are exactly those of the five original kinds.
    """
    v0 = float(rng.uniform(5.0, 8.5))
    length = v0 * (duration_s + 4) + 120.0
    curvature = 0.0
    if kind in ("curve_left", "curve_right"):
        curvature = (1 if kind == "curve_left" else -1) / float(rng.uniform(25.0, 40.0))
    road = RoadPath.from_curvature(length, float(rng.uniform(8.0, 25.0)), curvature)
    agents: list[Agent] = []
    ego = Ego(v0)
    obstacle_s = v0 * duration_s * (float(rng.uniform(0.3, 0.6)) if random_layout else 0.45) + 15.0

    def stop_behind(length_m: float) -> float:
        gap = EGO_FRONT_M + float(rng.uniform(*STOP_GAP_RANGE_M)) if random_layout else STOP_GAP_M
        return obstacle_s - length_m / 2 - gap

    if kind == "stop":
        # The car drives on 1 s after the scene ends, so a closed loop run past the scene can complete the route.
        category, size = _obstacle_car(rng, obstacle_scale)
        agents.append(
            Agent("stopped_car", category, size, obstacle_s, 0.0, 0.0, depart_t_s=duration_s + 1.0,
                  depart_speed_mps=v0)
        )
        ego = Ego(v0, stop_s_m=stop_behind(size[1]))
    elif kind == "swerve":
        truck = _scaled(_TRUCK, float(rng.uniform(0.7, 1.3))) if random_layout else _TRUCK
        agents.append(Agent("parked_truck", "vehicle.truck", truck, obstacle_s, 0.0, 0.0))
        ego = Ego(v0, swerve_center_s_m=obstacle_s)
    elif kind == "follow":
        agents.append(Agent("lead_car", "vehicle.car", _CAR, 16.0, 0.0, v0))
    elif kind in METRIC_KINDS + DEBRIS_KINDS:
        debris = kind in DEBRIS_KINDS
        category, size = (DEBRIS_CATEGORY, tuple(float(rng.uniform(*r)) for r in DEBRIS_WLH_RANGE_M)) if debris \
            else _obstacle_car(rng, obstacle_scale)
        # The near side beyond which the ego must nudge; nudge: from 0.6 m short of it to a full nudge;
        # stop_or_go: as often clear of the ego's path as blocking it by 0.1 m or more beyond a full nudge.
        edge = -CLEARANCE_M - EGO_WIDTH_M / 2
        near_side = float(rng.uniform(edge - 0.6, edge + MAX_NUDGE_M)) if kind.endswith("nudge") else \
            _either(rng, (-2.8, edge - 0.1), (edge + MAX_NUDGE_M + 0.1, 0.3))
        shift, halt = parked_car_response(near_side)
        stop_s = None
        if debris:
            # Placed by time, not distance (drive-on scenes too, so both kinds of scene look alike): the halt
            # behind it would start braking at onset_s.
            gap = EGO_FRONT_M + float(rng.uniform(*DEBRIS_STOP_GAP_RANGE_M))
            onset_s = max(duration_s - NUM_FUTURE_STEPS * STEP_S - float(rng.uniform(*DEBRIS_BRAKE_LEAD_RANGE_S)),
                          0.0)
            stop_s = v0 * onset_s + v0**2 / (2 * DEBRIS_BRAKE_MPS2)
            obstacle_s = stop_s + size[1] / 2 + gap
            agents.append(Agent("debris", category, size, obstacle_s, near_side - size[0] / 2, 0.0))
        else:
            agents.append(Agent("parked_car", category, size, obstacle_s, near_side - size[0] / 2, 0.0,
                                depart_t_s=duration_s + 1.0, depart_speed_mps=v0))
            stop_s = stop_behind(size[1]) if halt else None
        ego = Ego(v0, stop_s_m=stop_s, brake_mps2=DEBRIS_BRAKE_MPS2 if debris else Ego.brake_mps2) if halt else \
            Ego(v0, swerve_center_s_m=obstacle_s, swerve_offset_m=shift, swerve_ramp_m=12.0,
                swerve_hold_m=size[1] + 8.0)
    if kind != "swerve":
        agents.append(
            Agent(
                "oncoming_car",
                "vehicle.car",
                _CAR,
                float(rng.uniform(60, 110)),
                LANE_WIDTH_M,
                float(rng.uniform(4.0, 9.0)),
                oncoming=True,
            )
        )
    # Outside the default world a kerb car is left out where another car is parked (the draws stay the same);
    # the default world keeps its kerb cars as they always were, overlaps included.
    tidy = random_layout or kind in METRIC_KINDS + DEBRIS_KINDS
    kerb = agents[:1] if kind in METRIC_KINDS + DEBRIS_KINDS else []
    for i, s in enumerate(np.sort(rng.uniform(5.0, length - 60.0, size=4))):
        size, d = _CAR, -LANE_WIDTH_M / 2 - 2.2
        if random_layout:
            size = _scaled(_CAR, float(rng.uniform(0.7, 1.4)))
            d = -LANE_WIDTH_M / 2 - size[0] / 2 - float(rng.uniform(0.8, 2.0))
        if tidy and any(abs(s - k.s0_m) < (size[1] + k.size_wlh[1]) / 2 + 1.0 for k in kerb):
            continue
        kerb.append(Agent(f"parked_{i}", "vehicle.car", size, float(s), d, 0.0))
        agents.append(kerb[-1])
    for i in range(2):
        agents.append(
            Agent(
                f"pedestrian_{i}",
                "human.pedestrian.adult",
                _PEDESTRIAN,
                float(rng.uniform(10, length - 60)),
                float(rng.choice([-7.0, 8.5])),
                float(rng.uniform(0.8, 1.5)),
            )
        )
    agents.append(
        Agent(
            "barrier",
            "movable_object.barrier",
            _BARRIER,
            float(rng.uniform(20, length - 60)),
            LANE_WIDTH_M * 1.5 + 1.5,
            0.0,
        )
    )
    return Scenario(kind, road, ego, tuple(agents))
