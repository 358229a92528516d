"""Route results in the leaderboard's own JSON schema, so Bench2Drive tools and `vlga b2d-score` read them.

``results.json`` = ``{"_checkpoint": {"global_record", "progress", "records"}, "entry_status", "eligible",
"sensors", "values", "labels"}``; each record has ``index``, ``route_id``, ``scenario_name``, ``weather_id``,
``save_name``, ``town_name``, ``status``, ``num_infractions``, ``infractions`` (key -> messages),
``scores`` (``score_route`` = route completion %, ``score_penalty``, ``score_composed`` = driving score) and
``meta`` (``route_length`` m, ``duration_game`` s, ``duration_system`` s, plus the agent's per-tick
``run_step`` latency in ms and, from `vlga drive`, ``privileged``: what the agent reads besides its sensors). Scores are aggregated as the leaderboard's statistics manager does: means over
all routes, sample standard deviations, infractions per driven km (outside-lane infractions in km).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from vlga.atomic import atomic_write_bytes
from vlga.sim.criteria import (
    BLOCKED,
    COLLISION_PEDESTRIAN,
    COLLISION_STATIC,
    COLLISION_VEHICLE,
    INFRACTION_KEYS,
    MIN_SPEED,
    OUTSIDE_LANES,
    RED_LIGHT,
    ROUTE_DEVIATION,
    ROUTE_TIMEOUT,
    SCENARIO_TIMEOUT,
    STOP,
    YIELD_EMERGENCY,
    RouteCriteria,
)
from vlga.sim.routes import SimRoute

TOWN = "synth"
SENSOR_ICONS = {"sensor.camera.rgb": "carla_camera", "sensor.lidar.ray_cast": "carla_lidar",
                "sensor.other.gnss": "carla_gnss", "sensor.other.imu": "carla_imu",
                "sensor.speedometer": "carla_speedometer"}
#: The leaderboard's summary ``values``, in its ``labels`` order.
LABELS = {
    "Avg. driving score": "score_composed", "Avg. route completion": "score_route",
    "Avg. infraction penalty": "score_penalty", "Collisions with pedestrians": COLLISION_PEDESTRIAN,
    "Collisions with vehicles": COLLISION_VEHICLE, "Collisions with layout": COLLISION_STATIC,
    "Red lights infractions": RED_LIGHT, "Stop sign infractions": STOP, "Off-road infractions": OUTSIDE_LANES,
    "Route deviations": ROUTE_DEVIATION, "Route timeouts": ROUTE_TIMEOUT, "Agent blocked": BLOCKED,
    "Yield emergency vehicles infractions": YIELD_EMERGENCY, "Scenario timeouts": SCENARIO_TIMEOUT,
    "Min speed infractions": MIN_SPEED,
}
SCORES = ("score_composed", "score_route", "score_penalty")


def latency_ms(seconds: list[float]) -> dict[str, float]:
    """Per-tick wall times -> median and 95th percentile in ms (0 without ticks)."""
    if not seconds:
        return {"median": 0.0, "p95": 0.0}
    ms = 1000.0 * np.asarray(seconds)
    return {"median": round(float(np.median(ms)), 3), "p95": round(float(np.percentile(ms, 95)), 3)}


def route_record(index: int, route: SimRoute, criteria: RouteCriteria, duration_game_s: float,
                 duration_system_s: float, tick_seconds: list[float]) -> dict[str, Any]:
    """One finished route -> its leaderboard record."""
    infractions = {key: list(criteria.events[key]) for key in INFRACTION_KEYS}
    score_route, penalty = criteria.completion_percent, criteria.penalty()
    return {
        "index": index,
        "route_id": route.route_id,
        "scenario_name": route.scenario_name,
        "weather_id": 0,
        "save_name": route.save_name,
        "town_name": TOWN,
        "status": criteria.status(),
        "num_infractions": sum(map(len, infractions.values())),
        "infractions": infractions,
        "scores": {"score_route": round(score_route, 6), "score_penalty": round(penalty, 6),
                   "score_composed": round(max(score_route * penalty, 0.0), 6)},
        "meta": {"route_length": round(route.length_m, 3), "duration_game": round(duration_game_s, 3),
                 "duration_system": round(duration_system_s, 3), "ticks": len(tick_seconds),
                 "run_step_ms": latency_ms(tick_seconds)},
    }


def _infraction_amount(record: dict[str, Any], key: str) -> float:
    messages = record["infractions"][key]
    if key != OUTSIDE_LANES:
        return float(len(messages))
    # Metres outside, from "Agent went outside its route lanes for about <m> meters (...)", in km.
    return float(messages[0].split(" ")[8]) / 1000.0 if messages else 0.0


def global_record(records: list[dict[str, Any]], tick_seconds: list[float]) -> dict[str, Any]:
    """The leaderboard's ``global_record`` over ``records`` (all routes of the run)."""
    n = len(records)
    means = {k: round(sum(r["scores"][k] for r in records) / n, 6) for k in SCORES}
    std = {k: 0.0 if n == 1 else round(math.sqrt(sum((r["scores"][k] - means[k]) ** 2 for r in records) / (n - 1)),
                                         3) for k in SCORES}
    km = max(sum(r["meta"]["route_length"] / 1000.0 * r["scores"]["score_route"] / 100.0 for r in records), 0.001)
    infractions = {}
    for key in INFRACTION_KEYS:
        total = sum(_infraction_amount(r, key) for r in records)
        infractions[key] = round(total if key == OUTSIDE_LANES else total / km, 3)
    status = "Perfect"
    exceptions = []
    for r in records:
        if "Failed" in r["status"]:
            exceptions.append((r["route_id"], r["index"], r["status"]))
            status = "Failed"
        elif status == "Perfect" and r["status"] != "Perfect":
            status = r["status"]
    return {
        "index": -1, "route_id": -1, "status": status, "infractions": infractions,
        "scores_mean": means, "scores_std_dev": std,
        "meta": {"total_length": round(sum(r["meta"]["route_length"] for r in records), 3),
                 "duration_game": round(sum(r["meta"]["duration_game"] for r in records), 3),
                 "duration_system": round(sum(r["meta"]["duration_system"] for r in records), 3),
                 "exceptions": exceptions, "run_step_ms": latency_ms(tick_seconds)},
    }


def results(records: list[dict[str, Any]], total_routes: int, sensors: list[dict[str, Any]],
            tick_seconds: list[float]) -> dict[str, Any]:
    """The whole results file; ``global_record`` and the summary are filled once every route is done."""
    done = len(records) == total_routes
    record = global_record(records, tick_seconds) if done else {}
    values = [str(record["scores_mean"][k] if k in SCORES else record["infractions"][k]) for k in LABELS.values()
              ] if done else []
    return {
        "_checkpoint": {"global_record": record, "progress": [len(records), total_routes], "records": records},
        "entry_status": "Finished" if done else "Started",
        "eligible": done,
        "sensors": [SENSOR_ICONS[s["type"]] for s in sensors],
        "values": values,
        "labels": list(LABELS) if done else [],
    }


def write_json(path: Path, data: Any) -> Path:
    """All or nothing (a run stopped mid-write leaves the previous version)."""
    return atomic_write_bytes(path, (json.dumps(data, indent=1) + "\n").encode())
