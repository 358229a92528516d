"""``vlga drive``: run an agent through embedded routes, exactly as the leaderboard calls it, and score it.

Per route, like the CARLA leaderboard: the agent is built with ``(host, port)``, given the route with
``set_global_plan`` (thinned as the leaderboard's ``AutonomousAgent`` base thins it), set up with its config
path, asked for ``sensors()``, then ticked at 20 Hz: sensors are rendered at the ego's current pose (GNSS
with the leaderboard's noise unless ``--gnss-noise-deg 0``; seeded per route, like the agent's torch RNG),
``run_step(input_data, timestamp)`` returns a control, the world advances, the criteria update; finally
``destroy()``. An agent with a ``use_world(world)`` method (the privileged expert; ``VLGAAgent``, whose oracle
policy takes the world's GT pointmap) also gets the world; an agent's ``privileged`` (what it reads besides its
sensors, in words) goes into ``results.json`` as ``vlga_privileged`` and the summary.
The routes are held out from every split of the demo set unless ``--training-routes``
(:func:`vlga.sim.routes.route_scenes`); ``results.json``'s ``vlga_route_set`` and the summary say which.
Writes ``OUT/results.json`` (the leaderboard's schema, rewritten after every route),
``OUT/<save_name>/metric_info.json`` (ego state at 10 Hz, for Comfortness) and, with ``--video``,
``OUT/<save_name>/video.mp4``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from vlga.cli_args import ArgumentParser
from vlga.closed_loop.agent import VLGAAgent
from vlga.closed_loop.baselines import ConstantVelocityAgent
from vlga.closed_loop.config import load_agent_config
from vlga.config import ConfigError, read_yaml
from vlga.data.synth.writer import SynthConfig, synth_config
from vlga.sim.carla_world import carla_xy, carla_yaw_deg
from vlga.sim.criteria import MAX_TICKS, RouteCriteria
from vlga.sim.expert import PrivilegedExpert
from vlga.sim.results import latency_ms, results, route_record, write_json
from vlga.sim.routes import HELD_OUT_FIRST, SimRoute, global_plan, make_route, plan_sample_ids, route_scenes, \
    route_set_label
from vlga.sim.sensors import GNSS_NOISE_STD_DEG, SensorSuite
from vlga.sim.vehicle import VehicleParams
from vlga.sim.video import RouteVideo
from vlga.sim.world import SimWorld

DT_S = 0.05
METRIC_EVERY = 2  # ticks between metric_info frames (10 Hz)
BUILTIN_AGENTS: dict[str, type] = {"privileged": PrivilegedExpert, "constant-velocity": ConstantVelocityAgent}


@dataclass(frozen=True)
class AgentSpec:
    """How to build the agent of every route: its class and the path ``setup`` gets ("" for built-ins)."""

    name: str
    factory: Callable[[str, int], Any]
    config: str


def agent_spec(agent: str) -> AgentSpec:
    """``privileged`` | ``constant-velocity`` | the path of a ``VLGAAgent`` config (YAML or JSON)."""
    if agent in BUILTIN_AGENTS:
        return AgentSpec(agent, BUILTIN_AGENTS[agent], "")
    if not Path(agent).is_file():
        raise FileNotFoundError(f"--agent {agent}: not {' or '.join(BUILTIN_AGENTS)}, and no such agent config file")
    load_agent_config(agent)  # what every route's setup would refuse (a device not here) fails once, now
    return AgentSpec(Path(agent).stem, VLGAAgent, agent)


def _metric_frame(world: SimWorld) -> dict[str, list[float]]:
    """The ego's state as Bench2Drive's ``get_metric_info`` reports it (CARLA frame and units: deg/s)."""
    e = world.ego
    c, s = math.cos(e.yaw_rad), math.sin(e.yaw_rad)
    accel = e.accel_mps2 * carla_xy([c, s]) + e.lateral_accel_mps2 * carla_xy([-s, c])
    x, y = carla_xy(e.xy)
    return {"acceleration": [float(accel[0]), float(accel[1]), 0.0],
            "angular_velocity": [0.0, 0.0, -math.degrees(e.yaw_rate_rps)],
            "forward_vector": [c, -s, 0.0], "right_vector": [s, c, 0.0],
            "location": [float(x), float(y), 0.0], "rotation": [0.0, 0.0, carla_yaw_deg(e.yaw_rad)]}


def run_route(index: int, route: SimRoute, spec: AgentSpec, out: Path | None = None, video: bool = False,
              vehicle: VehicleParams = VehicleParams(), max_ticks: int = MAX_TICKS,
              gnss_noise_std_deg: float = GNSS_NOISE_STD_DEG
              ) -> tuple[dict[str, Any], list[float], list[dict]]:
    """Drive one route -> (its leaderboard record, per-tick ``run_step`` seconds, the agent's sensors).
    A route still running after ``max_ticks`` fails with Bench2Drive's "TickRuntime"."""
    route_seed = route.seed * 100_003 + route.index
    torch.manual_seed(route_seed)
    agent = spec.factory("localhost", 2000)
    gps, world_plan = global_plan(route)
    keep = plan_sample_ids(route.xy, route.options)
    agent.set_global_plan([gps[i] for i in keep], [world_plan[i] for i in keep])
    agent.setup(spec.config)
    sensors = agent.sensors()
    suite = SensorSuite(sensors, gnss_noise_std_deg, seed=route_seed)
    world = SimWorld(route, vehicle)
    if hasattr(agent, "use_world"):
        agent.use_world(world)
    privileged = getattr(agent, "privileged", None)
    criteria = RouteCriteria(route)
    recorder = RouteVideo(out / route.save_name / "video.mp4", sensors) if video and out else None
    ticks: list[float] = []
    metric: dict[str, Any] = {}
    failure = "TickRuntime"
    start = time.perf_counter()
    try:
        for tick in range(max_ticks):
            input_data = suite.read(world)
            t0 = time.perf_counter()
            try:
                control = agent.run_step(input_data, world.time_s)
            except Exception as exc:  # the leaderboard records a crashing agent and moves on
                print(f"vlga drive: {route.route_id}: agent crashed: {type(exc).__name__}: {exc}", file=sys.stderr)
                traceback.print_exc(limit=3, file=sys.stderr)
                failure = "Agent crashed"
                break
            ticks.append(time.perf_counter() - t0)
            if recorder is not None:
                recorder.add(world, input_data, agent, f"{route.route_id}  t={world.time_s:5.2f}s  "
                             f"v={world.ego.speed_mps:4.1f}m/s  steer={control.steer:+.2f} "
                             f"throttle={control.throttle:.2f} brake={control.brake:.2f}")
            criteria.update(world, world.tick(control, DT_S))
            if tick % METRIC_EVERY == 0:
                metric[str(world.frame)] = _metric_frame(world)
            if criteria.done:
                failure = ""
                break
    finally:
        agent.destroy()
        if recorder is not None:
            recorder.close()
    criteria.finish(failure)
    record = route_record(index, route, criteria, world.time_s, time.perf_counter() - start, ticks)
    record["meta"]["privileged"] = privileged
    if out is not None:
        write_json(out / route.save_name / "metric_info.json", metric)
    return record, ticks, sensors


def drive(agent: str, routes: int, seed: int, keyframes: int, out: Path, video: bool = False,
          progress: bool = True, max_ticks: int = MAX_TICKS,
          gnss_noise_std_deg: float = GNSS_NOISE_STD_DEG, training_routes: bool = False,
          world: SynthConfig = SynthConfig()) -> dict[str, Any]:
    """Run ``routes`` routes of seed ``seed`` in ``world`` (its kinds and layout; the demo set's by default),
    held-out scenes unless ``training_routes`` (:func:`vlga.sim.routes.route_scenes`); writes and returns the
    results (leaderboard schema, plus ``vlga_route_set``: which scenes, and whether the world trains on them;
    ``vlga_privileged``: what the agent reads besides its sensors, None for a sensors-only agent)."""
    spec = agent_spec(agent)
    target = out / "results.json"
    if target.exists():
        raise FileExistsError(f"{target}: results are already there; choose another --out")
    scenes = route_scenes(routes, training_routes, world)
    route_set = {"training_routes": training_routes, "seed": seed, "scenes": [f"synth-{i:04d}" for i in scenes],
                 "label": route_set_label(scenes, seed, training_routes, world)}
    records, all_ticks, sensors = [], [], []
    bar = tqdm(scenes, desc=f"vlga drive {spec.name}", unit="route", disable=not progress)
    for index, scene in enumerate(bar):
        record, ticks, sensors = run_route(index, make_route(scene, seed, keyframes, world), spec, out, video,
                                           max_ticks=max_ticks, gnss_noise_std_deg=gnss_noise_std_deg)
        records.append(record)
        all_ticks += ticks
        data = {**results(records, routes, sensors, all_ticks), "vlga_route_set": route_set,
                "vlga_privileged": record["meta"]["privileged"]}
        write_json(target, data)
        bar.set_postfix(DS=f"{sum(r['scores']['score_composed'] for r in records) / len(records):.1f}")
    return data


def world_config(path: Path) -> SynthConfig:
    """An overlay's ``data.synth`` (``configs/positive_control.yaml``) -> its SynthConfig; a file without one, or
    a bad field, fails in one line naming it."""
    data = read_yaml(path)
    data = data.get("data") if isinstance(data, dict) else None
    synth = data.get("synth") if isinstance(data, dict) else None
    if not isinstance(synth, dict):
        raise ConfigError(f"--world {path}: no data.synth mapping (SynthConfig fields) in it")
    try:
        return synth_config(synth)
    except ConfigError as exc:
        raise ConfigError(f"--world {path}: {exc}") from None


def success(record: dict[str, Any]) -> bool:
    """Bench2Drive's route success: Completed or Perfect, no infraction but minimum-speed ones."""
    return record["status"] in ("Completed", "Perfect") and not any(
        v for k, v in record["infractions"].items() if k != "min_speed_infractions")


def summary(data: dict[str, Any]) -> str:
    """Per-route lines and the run's Driving Score, Success Rate, route completion and latency."""
    records = data["_checkpoint"]["records"]
    lines = [f"{'route':<22} {'scenario':<16} {'status':<32} {'RC %':>6} {'DS':>6}  infractions"]
    for r in records:
        counts = ", ".join(f"{k} {len(v)}" for k, v in r["infractions"].items() if v and k != "min_speed_infractions")
        lines.append(f"{r['route_id']:<22} {r['scenario_name']:<16} {r['status']:<32} "
                     f"{r['scores']['score_route']:6.1f} {r['scores']['score_composed']:6.1f}  {counts or '-'}")
    n = len(records)
    ds = sum(r["scores"]["score_composed"] for r in records) / n
    rc = sum(r["scores"]["score_route"] for r in records) / n
    sr = 100.0 * sum(map(success, records)) / n
    ms = data["_checkpoint"]["global_record"]["meta"]["run_step_ms"] if data["_checkpoint"]["global_record"] \
        else latency_ms([])
    lines.append(f"Driving Score {ds:.2f} | Success Rate {sr:.1f} % | Route completion {rc:.2f} % | "
                 f"run_step median {ms['median']:.1f} ms, p95 {ms['p95']:.1f} ms ({n} routes)")
    if "vlga_route_set" in data:
        lines.append(data["vlga_route_set"]["label"])
    if data.get("vlga_privileged"):
        lines.append(f"PRIVILEGED agent: it reads the {data['vlga_privileged']}; an oracle's score, not a "
                     f"deployable policy's")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = ArgumentParser(prog="vlga drive", description="Drive an agent through the embedded routes as the "
                       "CARLA leaderboard calls it, and score it like Bench2Drive.")
    p.add_argument("--agent", required=True, help=f"{' | '.join(BUILTIN_AGENTS)} | AGENT_CONFIG.yaml (VLGAAgent)")
    p.add_argument("--routes", type=int, default=20,
                   help=f"number of routes; route i is scene synth-({HELD_OUT_FIRST}+i), held out from every split "
                        f"of the demo set ({HELD_OUT_FIRST} scenes; with --world, past its num_scenes), unless "
                        f"--training-routes")
    p.add_argument("--training-routes", action="store_true",
                   help="drive scenes synth-0000, synth-0001, ... instead: the demo set's (or --world's) training "
                        "scenes for seed 0 (the demo set's val scenes from route 21); the output says so")
    p.add_argument("--world", type=Path, metavar="OVERLAY.yaml",
                   help="drive the world an overlay's data.synth describes (e.g. configs/positive_control.yaml, "
                        "configs/geometry_world.yaml; its seed and keyframes give way to --seed and --keyframes): "
                        "held-out routes then start past its num_scenes")
    p.add_argument("--seed", type=int, default=0, help="scene seed, as `vlga synth --seed`")
    p.add_argument("--keyframes", type=int, default=SynthConfig().keyframes_per_scene,
                   help="scene length in 0.5 s keyframes, as `vlga synth --keyframes` (sets the route length)")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--video", action="store_true", help="write an MP4 per route")
    p.add_argument("--max-ticks", type=int, default=MAX_TICKS,
                   help=f"stop a route after this many 20 Hz ticks (Bench2Drive: {MAX_TICKS})")
    p.add_argument("--gnss-noise-deg", type=float, default=GNSS_NOISE_STD_DEG,
                   help=f"GNSS noise σ on latitude / longitude / altitude (the leaderboard's: "
                   f"{GNSS_NOISE_STD_DEG}; 0 gives exact fixes)")
    args = p.parse_args(argv)
    if args.routes < 1 or args.max_ticks < 1:
        raise ValueError(f"--routes and --max-ticks must be at least 1, got {args.routes} and {args.max_ticks}")
    if args.gnss_noise_deg < 0:
        raise ValueError(f"--gnss-noise-deg must be at least 0, got {args.gnss_noise_deg}")
    world = world_config(args.world) if args.world else SynthConfig()
    world = dataclasses.replace(world, seed=args.seed)
    print(route_set_label(route_scenes(args.routes, args.training_routes, world), args.seed, args.training_routes,
                          world))
    data = drive(args.agent, args.routes, args.seed, args.keyframes, args.out, args.video, max_ticks=args.max_ticks,
                 gnss_noise_std_deg=args.gnss_noise_deg, training_routes=args.training_routes, world=world)
    print(summary(data))
    print(f"wrote {args.out / 'results.json'}; score it with: vlga b2d-score {args.out / 'results.json'} "
          f"--total-routes {args.routes} --metric-dir {args.out}")
    crashed = [r["route_id"] for r in data["_checkpoint"]["records"] if r["status"].endswith("Agent crashed")]
    if crashed:
        print(f"error: the agent crashed on {', '.join(crashed)}", file=sys.stderr)
        return 1
    return 0
