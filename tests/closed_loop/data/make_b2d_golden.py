"""Write synthetic Bench2Drive evaluations and score them with the official tools (run by hand, not in CI).

    python tests/closed_loop/data/make_b2d_golden.py [--mirror GIT_DIR] [--out DIR]

``--mirror`` is a git clone (bare is fine) of Thinklab-SJTU/Bench2Drive. For each protocol version this
reads that version's ``tools/merge_route_json.py``, ``tools/ability_benchmark.py`` and
``tools/efficiency_smoothness_benchmark.py`` and ``leaderboard/data/bench2drive220.xml`` into a temporary
folder and runs them unmodified on every case. Only CARLA is replaced, by a stub package written here
(``carla`` and CARLA's ``agents.navigation.global_route_planner``): its route planner returns, for each
pair of consecutive route positions, waypoints whose junction flags come from a plan drawn below, so the
junction completion that vlga reads as input is one the official script derives itself.

Written under ``--out`` (nothing of upstream): ``<case>/results/*.json`` (leaderboard result files),
``metrics/<save_name>/metric_info.json`` (shared by all cases), ``junction_completion.json`` (route id ->
fraction, Traffic Sign routes) and ``<case>/official.json``: per protocol, the order in which the official
merge globbed the result files (it breaks ties between duplicates) and the figures the official scripts
wrote or printed, unrounded.
"""

from __future__ import annotations

import argparse
import ast
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_MIRROR = Path("/work/.mirror/Thinklab-SJTU+Bench2Drive/repo")
#: protocol name (as ``vlga b2d-score --protocol``) -> upstream commit whose tools define it.
PROTOCOL_COMMITS = {"0.0.4": "7ec25d1", "0.0.3": "c644989", "pre-0.0.3": "08ebde3"}
TOOLS = ("tools/merge_route_json.py", "tools/ability_benchmark.py", "tools/efficiency_smoothness_benchmark.py")
ROUTES_XML = "leaderboard/data/bench2drive220.xml"
INFRACTION_KEYS = (
    "collisions_layout", "collisions_pedestrian", "collisions_vehicle", "red_light", "stop_infraction",
    "outside_route_lanes", "min_speed_infractions", "yield_emergency_vehicle_infractions",
    "scenario_timeouts", "route_dev", "vehicle_blocked", "route_timeout")
#: Penalty factor and message of each count-based infraction, as the leaderboard writes them.
PENALTIES = {
    "collisions_pedestrian": (0.5, "Agent collided against object with type=walker.pedestrian.0001 and id=41"),
    "collisions_vehicle": (0.6, "Agent collided against object with type=vehicle.lincoln.mkz and id=77"),
    "collisions_layout": (0.65, "Agent collided against object with type=static.prop and id=3"),
    "red_light": (0.7, "Agent ran a red light 1234 at (x=12.3, y=45.6, z=0.1)"),
    "stop_infraction": (0.8, "Agent ran a stop with id=987 at (x=1.2, y=3.4, z=0.0)"),
    "scenario_timeouts": (0.7, "Agent timed out a scenario"),
    "yield_emergency_vehicle_infractions": (0.7, "Agent failed to yield to an emergency vehicle"),
}
FAILURES = ("Failed - Agent got blocked", "Failed - Agent timed out", "Failed - Agent deviated from the route",
            "Failed - Simulation crashed", "Failed - Agent crashed", "Failed")
METRIC_POOL = 16

CARLA_STUB = '''"""Stand-in for the CARLA client library: only what the Bench2Drive tools touch, nothing simulated."""


class Location:
    def __init__(self, x=0.0, y=0.0, z=0.0):
        self.x, self.y, self.z = x, y, z


class Map:
    def __init__(self, name, xodr=""):
        self.name = name


class World:
    def __init__(self, town):
        self._map = Map(town)

    def get_map(self):
        return self._map


class Client:
    def __init__(self, host, port):
        pass

    def set_timeout(self, seconds):
        pass

    def load_world(self, town):
        return World(town)
'''
PLANNER_STUB = '''"""Stand-in for CARLA's route planner: waypoints and junction flags from the generator's plan file."""
import json
import os

with open(os.environ["B2D_STUB_PLAN"]) as _f:
    _PLAN = json.load(_f)


class Waypoint:
    def __init__(self, is_junction):
        self.is_junction = is_junction


class GlobalRoutePlanner:
    def __init__(self, wmap, sampling_resolution):
        pass

    def trace_route(self, origin, destination):
        key = repr((origin.x, origin.y, origin.z, destination.x, destination.y, destination.z))
        return [(Waypoint(flag), None) for flag in _PLAN[key]]
'''


def git_show(mirror: Path, commit: str, path: str) -> str:
    return subprocess.run(["git", "-C", str(mirror), "show", f"{commit}:{path}"], check=True,
                          capture_output=True, text=True).stdout


def parse_routes(xml_text: str) -> list[dict]:
    routes = []
    for route in ET.fromstring(xml_text).findall("route"):
        scenario = route.find("scenarios").find("scenario")
        positions = [tuple(float(p.get(a)) for a in "xyz") for p in route.find("waypoints").findall("position")]
        routes.append({"id": route.get("id"), "town": route.get("town"), "type": scenario.get("type"),
                       "name": scenario.get("name"), "positions": positions})
    return routes


def traffic_sign_types(ability_script: str) -> set[str]:
    """The scenario types of the script's own Traffic Sign list (its ``Ability`` literal)."""
    for node in ast.parse(ability_script).body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["Ability"]:
            return set(ast.literal_eval(node.value)["Traffic_Signs"])
    raise RuntimeError("no 'Ability' table in ability_benchmark.py")


def plan_junctions(routes: list[dict], types: set[str], rng: np.random.Generator
                   ) -> tuple[dict[str, list[bool]], dict[str, float]]:
    """Segment key -> waypoint junction flags, and route id -> junction completion ((k + 8) / n), for the
    routes of ``types``."""
    plan: dict[str, list[bool]] = {}
    for route in routes:
        if route["type"] not in types:
            continue
        segments = list(zip(route["positions"][:-1], route["positions"][1:], strict=True))
        # Mostly mid-route junctions; some close to the end, where k + 8 may exceed the route.
        start = int(rng.integers(0, len(segments))) if rng.random() < 0.2 else int(
            rng.integers(len(segments) // 5, max(len(segments) // 5 + 1, 3 * len(segments) // 4)))
        for i, (a, b) in enumerate(segments):
            key = repr((*a, *b))
            if key not in plan:
                n = int(rng.integers(1, 4))
                in_junction = start <= i < start + 4
                plan[key] = [in_junction and j >= n // 2 for j in range(n)]
    completion = {}
    for route in routes:
        if route["type"] not in types:
            continue
        flags = [f for a, b in zip(route["positions"][:-1], route["positions"][1:], strict=True)
                 for f in plan[repr((*a, *b))]]
        if True not in flags:
            raise RuntimeError(f"route {route['id']}: plan has no junction; change the seed")
        completion[route["id"]] = float(flags.index(True) + 1 + 8) / len(flags)
    return plan, completion


def metric_info(rng: np.random.Generator, frames: int, rough: float, wrap: bool) -> dict[str, dict]:
    """One ego track at 10 Hz: smooth random accelerations, ``rough`` scaling spikes that break comfort."""
    t = np.arange(frames)
    kernel = np.ones(5) / 5
    lon = np.convolve(rng.normal(0.0, 1.0, frames + 4), kernel, "valid") + rough * (rng.random(frames) < 0.08)
    lat = np.convolve(rng.normal(0.0, 1.0, frames + 4), kernel, "valid") * (1 + rough)
    yaw_rate = np.convolve(rng.normal(0.0, 0.3, frames + 4), kernel, "valid") * (1 + rough / 4)
    if wrap:  # an angle-like signal stepping across +-pi, which the official unwrap folds back
        yaw_rate = np.where(t % 7 < 3, np.pi - 0.01, -np.pi + 0.01)
    heading = np.cumsum(yaw_rate) * 0.1
    forward = np.stack([np.cos(heading), np.sin(heading)], -1)
    right = np.stack([-np.sin(heading), np.cos(heading)], -1)
    accel = lon[:, None] * forward + lat[:, None] * right
    accel, yaw_rate, forward, right, heading_deg = (np.round(x, 4).tolist() for x in (
        accel, yaw_rate, forward, right, np.degrees(heading)))
    return {str(i): {"acceleration": [*accel[i], 0.0], "angular_velocity": [0.0, 0.0, yaw_rate[i]],
                     "forward_vector": [*forward[i], 0.0], "right_vector": [*right[i], 0.0],
                     "location": [i * 0.5, 0.0, 0.0], "rotation": [0.0, heading_deg[i], 0.0]}
            for i in range(frames)}


def min_speed_messages(rng: np.random.Generator) -> list[str]:
    values = [round(float(rng.uniform(15.0, 160.0)), 2) for _ in range(int(rng.integers(1, 4)))]
    if rng.random() < 0.15:
        values.append(round(float(rng.uniform(1001.0, 3000.0)), 2))  # dropped by the official script
    if rng.random() < 0.1:
        values.append(100)  # the harness writes an integer when it had no speed samples
    return [f"Average speed is {v}% of the surrounding traffic's one" for v in values]


def make_record(route: dict, rep: int, rng: np.random.Generator, completion: float | None,
                status: str | None = None) -> dict:
    """A leaderboard record for ``route``: a random outcome, or the given ``status`` on a failed route."""
    infractions = {k: [] for k in INFRACTION_KEYS}
    if rng.random() < 0.6:
        infractions["min_speed_infractions"] = min_speed_messages(rng)
    outcome = "custom" if status else rng.choice(["perfect", "completed", "infraction", "failed"],
                                                 p=[0.25, 0.15, 0.2, 0.4])
    if outcome == "perfect":
        infractions["min_speed_infractions"] = []
    if outcome in ("perfect", "completed"):
        score_route = 100.0
    elif outcome == "infraction":
        score_route = 100.0
        kinds = rng.choice(list(PENALTIES), size=int(rng.integers(1, 3)))
        for kind in kinds:
            infractions[str(kind)].append(PENALTIES[str(kind)][1])
        if rng.random() < 0.2:
            infractions["outside_route_lanes"].append(
                "Agent went outside its route lanes for about 4.2 meters (1.3% of the completed route)")
    else:
        status = status or str(rng.choice(FAILURES))
        if completion is not None and rng.random() < 0.7:  # near the junction, on either side
            score_route = float(np.clip(100 * completion + rng.uniform(-6.0, 6.0), 0.0, 99.9))
        else:
            score_route = float(rng.uniform(0.0, 99.9))
        if completion is not None and rng.random() < 0.35:
            infractions[str(rng.choice(["red_light", "stop_infraction"]))].append("Agent ran it")
        elif rng.random() < 0.3:
            infractions["collisions_vehicle"].append(PENALTIES["collisions_vehicle"][1])
        if "blocked" in status:
            infractions["vehicle_blocked"].append("Agent got blocked at (x=1.0, y=2.0, z=0.0)")
        if "timed out" in status:
            infractions["route_timeout"].append("Route timeout.")
        if "deviated" in status:
            infractions["route_dev"].append("Agent deviated from the route at (x=3.0, y=4.0, z=0.0)")
    penalty = 1.0
    for kind, messages in infractions.items():
        penalty *= PENALTIES[kind][0] ** len(messages) if kind in PENALTIES else 1.0
    num = sum(map(len, infractions.values()))
    if status is None:
        status = "Perfect" if num == 0 else "Completed"
    score_route = round(score_route, 6)
    return {"index": 0, "route_id": f"RouteScenario_{route['id']}_rep{rep}", "status": status,
            "num_infractions": num, "infractions": infractions,
            "scores": {"score_route": score_route, "score_penalty": round(penalty, 6),
                       "score_composed": round(max(score_route * penalty, 0.0), 6)},
            "meta": {"route_length": 1000.0, "duration_game": 100.0, "duration_system": 300.0},
            "scenario_name": route["name"], "weather_id": 0,
            "save_name": f"ego_track_{int(rng.integers(0, METRIC_POOL)):02d}"}


def result_file(records: list[dict]) -> dict:
    records = sorted(records, key=lambda r: (int(r["route_id"].split("_")[1]), int(r["route_id"].split("_rep")[-1])))
    for i, record in enumerate(records):
        record["index"] = i
    return {"_checkpoint": {"global_record": {}, "progress": [len(records), len(records)], "records": records},
            "entry_status": "Finished", "eligible": True, "sensors": [], "values": [], "labels": []}


def make_cases(routes: list[dict], completion: dict[str, float], rng: np.random.Generator
               ) -> dict[str, dict[str, dict]]:
    """Case name -> result file name -> result JSON."""
    def rec(route, rep=0, status=None):
        return make_record(route, rep, rng, completion.get(route["id"]), status)

    order = [routes[i] for i in rng.permutation(len(routes))]
    give_way = [r for r in order if r["type"] in ("InvadingTurn", "YieldToEmergencyVehicle")]
    subset = give_way[:2] + [r for r in order if r not in give_way[:2]][:68]
    partial = [rec(r) for r in subset[:-2]]
    partial.append(rec(subset[-2], status="Started"))  # not a status the leaderboard writes
    partial.append(rec(subset[-1], status="Failed - Agent got blocked"))
    # A full evaluation resumed twice: the second file repeats 12 routes of the first, the third adds
    # second repetitions of 3 routes.
    first, second, third = routes[:110], routes[98:180], routes[180:]
    full = {"part_a.json": result_file([rec(r) for r in first]),
            "part_b.json": result_file([rec(r) for r in second]),
            "part_c.json": result_file([rec(r) for r in third] + [rec(r, rep=1) for r in routes[5:8]])}
    return {"routes70": {"eval.json": result_file(partial)}, "routes220_resumed": full}


def write_stub(root: Path, plan: dict[str, list[bool]], towns: set[str]) -> dict[str, str]:
    """Stub packages, fake OpenDrive files and CarlaUE4.sh; the environment that points the tools at them."""
    (root / "stub" / "agents" / "navigation").mkdir(parents=True)
    (root / "stub" / "carla.py").write_text(CARLA_STUB)
    (root / "stub" / "agents" / "__init__.py").write_text("")
    (root / "stub" / "agents" / "navigation" / "__init__.py").write_text("")
    (root / "stub" / "agents" / "navigation" / "global_route_planner.py").write_text(PLANNER_STUB)
    (root / "plan.json").write_text(json.dumps(plan))
    maps = root / "carla" / "CarlaUE4" / "Content" / "Carla" / "Maps" / "OpenDrive"
    maps.mkdir(parents=True)
    for town in towns:
        (maps / f"{town}.xodr").write_text("<OpenDRIVE/>")
    server = root / "carla" / "CarlaUE4.sh"
    server.write_text("#!/bin/sh\nexit 0\n")
    server.chmod(0o755)
    return {**os.environ, "PYTHONPATH": str(root / "stub"), "CARLA_ROOT": str(root / "carla"),
            "B2D_STUB_PLAN": str(root / "plan.json")}


def run_official(mirror: Path, commit: str, results: dict[str, dict], metrics: Path, work: Path,
                 env: dict[str, str]) -> tuple[list[str], dict]:
    """Run one version's three tools on one case -> (globbed file order, their figures)."""
    tools = work / "tools"
    tools.mkdir(parents=True)
    for path in (*TOOLS, ROUTES_XML):
        (tools / Path(path).name).write_text(git_show(mirror, commit, path))
    folder = work / "results"
    folder.mkdir()
    for name, data in results.items():
        (folder / name).write_text(json.dumps(data))
    order = [Path(p).name for p in glob.glob(f"{folder}/*.json")]  # what the merge's glob will see
    py = sys.executable
    subprocess.run([py, str(tools / "merge_route_json.py"), "-f", str(folder)], check=True, env=env,
                   capture_output=True, cwd=work)
    subprocess.run([py, str(tools / "ability_benchmark.py"), "-f", str(tools / "bench2drive220.xml"),
                    "-r", "merged.json"], check=True, env=env, capture_output=True, cwd=folder)
    printed = subprocess.run([py, str(tools / "efficiency_smoothness_benchmark.py"), "-f", "merged.json",
                              "-m", str(metrics)], check=True, env=env, capture_output=True, text=True,
                             cwd=folder).stdout
    merged = json.loads((folder / "merged.json").read_text())
    ability = json.loads((folder / "merged_ability.json").read_text())
    figures = {"driving score": merged["driving score"], "success rate": merged["success rate"],
               "eval num": merged["eval num"],
               "Driving Efficiency": float(re.search(r"Driving Efficiency=(\S+)", printed).group(1)),
               "Driving Smoothness": float(re.search(r"Driving Smoothness=(\S+)", printed).group(1)),
               "ability": ability}
    return order, figures


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mirror", type=Path, default=DEFAULT_MIRROR, help="git dir of Thinklab-SJTU/Bench2Drive")
    p.add_argument("--out", type=Path, default=HERE / "b2d_golden")
    p.add_argument("--seed", type=int, default=16)
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    routes = parse_routes(git_show(args.mirror, PROTOCOL_COMMITS["0.0.4"], ROUTES_XML))
    for commit in PROTOCOL_COMMITS.values():
        if parse_routes(git_show(args.mirror, commit, ROUTES_XML)) != routes:
            raise RuntimeError(f"{ROUTES_XML} differs at {commit}; one plan no longer fits all versions")
    # Every version's Traffic Sign types are among 0.0.4's (pre-0.0.3 misspells one, matching no route).
    types = traffic_sign_types(git_show(args.mirror, PROTOCOL_COMMITS["0.0.4"], TOOLS[1]))
    plan, completion = plan_junctions(routes, types, rng)
    if args.out.exists():
        shutil.rmtree(args.out)
    metrics = args.out / "metrics"
    for k in range(METRIC_POOL):
        frames = [12, 20, 21, 35, 40, 47, 60, 64][k % 8]
        track = metric_info(rng, frames, rough=[0.0, 0.0, 2.5, 5.0][k % 4], wrap=k == METRIC_POOL - 1)
        (metrics / f"ego_track_{k:02d}").mkdir(parents=True)
        (metrics / f"ego_track_{k:02d}" / "metric_info.json").write_text(json.dumps(track, separators=(",", ":")))
    (args.out / "junction_completion.json").write_text(json.dumps(completion, indent=0) + "\n")
    for case, results in make_cases(routes, completion, rng).items():
        (args.out / case / "results").mkdir(parents=True)
        for name, data in results.items():
            (args.out / case / "results" / name).write_text(json.dumps(data, separators=(",", ":")) + "\n")
        official: dict = {"protocols": {}}
        for protocol, commit in PROTOCOL_COMMITS.items():
            with tempfile.TemporaryDirectory() as tmp:
                env = write_stub(Path(tmp), plan, {r["town"] for r in routes})
                order, figures = run_official(args.mirror, commit, results, metrics.resolve(),
                                              Path(tmp) / "run", env)
            official["protocols"][protocol] = {"commit": commit, "file_order": order, **figures}
        official["source"] = (
            "Thinklab-SJTU/Bench2Drive tools/merge_route_json.py, tools/ability_benchmark.py and "
            "tools/efficiency_smoothness_benchmark.py at the commit named per protocol, run unmodified by "
            "tests/closed_loop/data/make_b2d_golden.py with CARLA stubbed (junction flags from its plan).")
        (args.out / case / "official.json").write_text(json.dumps(official, indent=1) + "\n")
        print(case, {p: (f["driving score"], f["ability"]["mean"]) for p, f in official["protocols"].items()})


if __name__ == "__main__":
    main()
