"""Bench2Drive leaderboard result files -> per-route records.

Each harness run writes a JSON whose ``_checkpoint.records`` list holds one entry per finished route:
``route_id`` (``RouteScenario_<id>_rep<k>``), ``scenario_name`` (``<ScenarioType>_<n>``), ``status``
(``Perfect`` or ``Completed``: route finished without or with infractions; ``Failed`` or
``Failed - <reason>``; nothing else, see ``status_is_known``), ``scores`` (``score_route`` = route
completion %, ``score_composed`` = driving score of the route), ``infractions`` (type -> list of
messages) and ``save_name`` (the folder holding that route's ``metric_info.json``).

A route number present more than once (a resumed run written to a second file, or repetitions) is an
error unless a policy says which records count (``resolve_duplicates``):

* ``last``: the last record (in the order of the files given, then within a file) replaces the others.
* ``all``: what ``tools/merge_route_json.py`` does: every record counts towards Driving Score, Success
  Rate, Efficiency and Comfortness; the per-skill rates read one record per route, the one
  ``tools/ability_benchmark.py`` finds first in the merged list (sorted by ``route_id`` string,
  descending): the greatest ``route_id``, ties going to the earliest file given (officially the
  directory listing order, which the command line replaces here).
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

DuplicatePolicy = Literal["error", "last", "all"]
DUPLICATE_POLICIES: tuple[DuplicatePolicy, ...] = ("error", "last", "all")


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
    source: Path | None = None


def status_is_known(status: str) -> bool:
    """Whether the leaderboard writes this route status (anything else counts as failed, with a warning)."""
    return status in ("Perfect", "Completed", "Failed") or status.startswith("Failed - ")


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
    """All records of all files, in the order given (duplicates kept; see ``resolve_duplicates``)."""
    records = []
    for path in paths:
        data = read_json(path)
        try:
            raw_records = data["_checkpoint"]["records"]
        except (KeyError, TypeError):
            raise ResultError(f"{path}: no '_checkpoint.records' list (not a leaderboard result file)"
                              ) from None
        if not isinstance(raw_records, list):
            raise ResultError(f"{path}: '_checkpoint.records' is not a list")
        records.extend(_record(raw, path, i, types) for i, raw in enumerate(raw_records))
    return records


def resolve_duplicates(records: list[RouteRecord], policy: DuplicatePolicy
                       ) -> tuple[list[RouteRecord], list[RouteRecord]]:
    """-> (records for DS / SR / Efficiency / Comfortness, one record per route for the skills)."""
    if policy not in DUPLICATE_POLICIES:
        raise ResultError(f"unknown duplicate policy '{policy}'; expected one of {', '.join(DUPLICATE_POLICIES)}")
    by_route: dict[str, list[RouteRecord]] = {}
    for record in records:
        by_route.setdefault(route_number(record.route_id), []).append(record)
    repeated = {number: group for number, group in by_route.items() if len(group) > 1}
    if not repeated or policy == "last":
        kept = [group[-1] for group in by_route.values()]
        return kept, kept
    if policy == "all":
        # max() keeps the first of equal keys: the earliest record, as the official stable sort does.
        return list(records), [max(group, key=lambda r: r.route_id) for group in by_route.values()]
    number, group = next(iter(repeated.items()))
    files = ", ".join(str(r.source) for r in group)
    more = f" (and {len(repeated) - 1} more routes)" if len(repeated) > 1 else ""
    raise ResultError(f"route {number} has {len(group)} records, in {files}{more}; pass --duplicates last "
                      "(keep the last) or --duplicates all (count every record, as the official merge does)")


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
                       raw.get("save_name"), path)
