"""Bench2Drive leaderboard result files -> per-route records.

Each harness run writes a JSON whose ``_checkpoint.records`` list holds one entry per finished route:
``route_id`` (``RouteScenario_<id>_rep<k>``), ``scenario_name`` (``<ScenarioType>_<n>``), ``status``
(``Completed``/``Perfect`` or a failure text), ``scores`` (``score_route`` = route completion %,
``score_composed`` = driving score of the route), ``infractions`` (type -> list of messages) and
``save_name`` (the folder holding that route's ``metric_info.json``).
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class ResultError(ValueError):
    """A result, route or metric file is missing or malformed; the message is one line naming it."""


@dataclass(frozen=True)
class RouteRecord:
    route_id: str
    scenario_type: str
    status: str
    score_route: float
    score_composed: float
    infractions: dict[str, list[str]]
    save_name: str | None


def route_number(route_id: str) -> str:
    """``RouteScenario_1711_rep0`` -> ``1711`` (how the Bench2Drive tools match records to routes)."""
    parts = route_id.split("_")
    if len(parts) < 2:
        raise ValueError(f"route_id '{route_id}' is not RouteScenario_<id>_rep<k>")
    return parts[1]


def read_json(path: Path) -> Any:
    if not path.exists():
        raise ResultError(f"{path}: file not found")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultError(f"{path}: not valid JSON ({exc})") from None


def route_types(routes_xml: Path) -> dict[str, str]:
    """Route id -> type of its (first) scenario, from a leaderboard routes XML such as bench2drive220.xml."""
    if not routes_xml.exists():
        raise ResultError(f"{routes_xml}: file not found")
    try:
        root = ET.parse(routes_xml).getroot()
    except ET.ParseError as exc:
        raise ResultError(f"{routes_xml}: not valid XML ({exc})") from None
    out = {}
    for route in root.iter("route"):
        scenario = route.find("scenarios/scenario")
        if route.get("id") is None or scenario is None or scenario.get("type") is None:
            raise ResultError(f"{routes_xml}: route {route.get('id')} has no id or no scenario type")
        out[route.get("id")] = scenario.get("type")
    return out


def load_records(paths: list[Path], types: dict[str, str] | None = None) -> list[RouteRecord]:
    """All records of all files; a route evaluated twice (a resumed run) keeps its last record."""
    by_route: dict[str, RouteRecord] = {}
    for path in paths:
        data = read_json(path)
        try:
            raw_records = data["_checkpoint"]["records"]
        except (KeyError, TypeError):
            raise ResultError(f"{path}: no '_checkpoint.records' list (not a leaderboard result file)"
                              ) from None
        for i, raw in enumerate(raw_records):
            record = _record(raw, path, i, types)
            by_route[route_number(record.route_id)] = record
    return list(by_route.values())


def _record(raw: Any, path: Path, index: int, types: dict[str, str] | None) -> RouteRecord:
    where = f"{path}: _checkpoint.records[{index}]"
    try:
        route_id = str(raw["route_id"])
        number = route_number(route_id)
        scores = raw["scores"]
        infractions = {str(k): [str(m) for m in v] for k, v in raw["infractions"].items()}
        status, score_route, score_composed = str(raw["status"]), float(scores["score_route"]), float(
            scores["score_composed"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ResultError(f"{where}: malformed record ({type(exc).__name__}: {exc})") from None
    if types is not None:
        if number not in types:
            raise ResultError(f"{where}: route {number} is not in the routes file")
        scenario_type = types[number]
    else:
        name = raw.get("scenario_name")
        if not isinstance(name, str) or not name:
            raise ResultError(f"{where}: no 'scenario_name'; pass --routes to map routes to scenario types")
        scenario_type = re.sub(r"_\d+$", "", name)
    return RouteRecord(route_id, scenario_type, status, score_route, score_composed, infractions,
                       raw.get("save_name"))
