"""Bench2Drive's route success and per-skill ("multi-ability") success rates, per protocol version.

The rules of ``tools/ability_benchmark.py`` of Thinklab-SJTU/Bench2Drive, in the three versions that give
different numbers (DS, SR, Efficiency and Comfortness are the same in all three):

* ``0.0.4`` (default; "Release Bench2Drive 0.0.4", 7ec25d1).
* ``0.0.3`` ("public benchmark v0.0.3", c644989; unchanged up to the 0.0.3 branch head 2645714).
* ``pre-0.0.3`` (the script of 2dafce5 .. 08ebde3, Jul-Aug 2024).

Rules common to all three:

* A route succeeds when its status is exactly ``Completed`` or ``Perfect`` and no infraction list other
  than ``min_speed_infractions`` is non-empty; any other status is a failure.
* A route's scenario type is the type of the first scenario of its route in the routes XML. Routes with
  no record are left out of every skill (numerator and denominator).
* Each skill lists scenario types; a route adds 1 to the denominator of every skill listing its type, and
  1 to their numerators if it succeeded. A type may be in several skills (e.g. Emergency Brake and
  Traffic Sign).
* "Past its junction": along the route's dense waypoints (CARLA's route planner at 1 m between the XML's
  positions), let ``k`` be the 1-based index of the first junction waypoint and ``n`` their number; the
  junction completion is ``(k + 8) / n``. A route is past its junction when ``score_route / 100`` is
  strictly greater than that and its ``stop_infraction`` and ``red_light`` lists are empty. The waypoints
  come from CARLA's map, so here the junction completion is an input (route id -> fraction).
* The mean is over the five skills.

Where the versions differ:

* Spellings. Since 0.0.3 the skill lists spell every type as ``bench2drive220.xml`` does. Before, four were
  misspelled (``_PRE_V003_SPELLINGS``), so their 20 routes counted in no skill through those entries.
* Traffic Sign. Up to 0.0.3, every Traffic Sign route adds a second entry: 1 to the Traffic Sign
  denominator, and 1 to its numerator if past its junction. In 0.0.4 a Traffic Sign route that failed but
  is past its junction adds 1 to the numerator only; no second entry.

Where the official script stops with an error (a skill with no evaluated route: division by zero) the
rate here is None, and so is the mean.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from vlga.closed_loop.records import RouteRecord, route_number

SKILL_NAMES = ("Merging", "Overtaking", "Emergency Brake", "Give Way", "Traffic Sign")
TRAFFIC_SIGN = "Traffic Sign"

_SKILLS_V003: dict[str, frozenset[str]] = {
    "Merging": frozenset({
        "CrossingBicycleFlow", "EnterActorFlow", "HighwayExit", "InterurbanActorFlow", "HighwayCutIn",
        "InterurbanAdvancedActorFlow", "MergerIntoSlowTrafficV2", "MergerIntoSlowTraffic",
        "NonSignalizedJunctionLeftTurn", "NonSignalizedJunctionRightTurn",
        "NonSignalizedJunctionLeftTurnEnterFlow", "ParkingExit", "SequentialLaneChange",
        "SignalizedJunctionLeftTurn", "SignalizedJunctionRightTurn", "SignalizedJunctionLeftTurnEnterFlow"}),
    "Overtaking": frozenset({
        "Accident", "AccidentTwoWays", "ConstructionObstacle", "ConstructionObstacleTwoWays",
        "HazardAtSideLaneTwoWays", "HazardAtSideLane", "ParkedObstacleTwoWays", "ParkedObstacle",
        "VehicleOpensDoorTwoWays"}),
    "Emergency Brake": frozenset({
        "BlockedIntersection", "DynamicObjectCrossing", "HardBreakRoute", "OppositeVehicleTakingPriority",
        "OppositeVehicleRunningRedLight", "ParkingCutIn", "PedestrianCrossing", "ParkingCrossingPedestrian",
        "StaticCutIn", "VehicleTurningRoute", "VehicleTurningRoutePedestrian", "ControlLoss"}),
    "Give Way": frozenset({"InvadingTurn", "YieldToEmergencyVehicle"}),
    "Traffic Sign": frozenset({
        "BlockedIntersection", "OppositeVehicleTakingPriority", "OppositeVehicleRunningRedLight",
        "PedestrianCrossing", "VehicleTurningRoute", "VehicleTurningRoutePedestrian", "EnterActorFlow",
        "CrossingBicycleFlow", "NonSignalizedJunctionLeftTurn", "NonSignalizedJunctionRightTurn",
        "NonSignalizedJunctionLeftTurnEnterFlow", "SignalizedJunctionLeftTurn", "SignalizedJunctionRightTurn",
        "SignalizedJunctionLeftTurnEnterFlow", "T_Junction", "VanillaNonSignalizedTurn",
        "VanillaSignalizedTurnEncounterGreenLight", "VanillaSignalizedTurnEncounterRedLight",
        "VanillaNonSignalizedTurnEncounterStopsign"}),
}
#: bench2drive220.xml's spelling -> the pre-0.0.3 script's, which matched no route.
_PRE_V003_SPELLINGS = {
    "MergerIntoSlowTraffic": "MergeIntoSlowTraffic",
    "VehicleOpensDoorTwoWays": "VehicleOpenDoorTwoWays",
    "ParkingCrossingPedestrian": "ParkingCrossingPedestrain",
    "VanillaNonSignalizedTurnEncounterStopsign": "VanillaNonSignalizedTurnEncouterStopsign",
}
IGNORED_INFRACTION = "min_speed_infractions"
SUCCESS_STATUSES = ("Completed", "Perfect")
#: Route points past the first junction waypoint, so the junction's trigger volume is behind the ego.
JUNCTION_MARGIN_POINTS = 8


@dataclass(frozen=True)
class Protocol:
    """One version of the official per-skill rules."""

    name: str
    upstream: str
    skills: Mapping[str, frozenset[str]]
    #: "second_entry": every Traffic Sign route adds a past-its-junction entry (num. and denom.);
    #: "failed_past_junction": a failed Traffic Sign route past its junction adds to the numerator only.
    traffic_sign_rule: Literal["second_entry", "failed_past_junction"]

    def needs_junction(self, record: RouteRecord) -> bool:
        """Whether this record's Traffic Sign count depends on its junction completion."""
        if record.scenario_type not in self.skills[TRAFFIC_SIGN]:
            return False
        return self.traffic_sign_rule == "second_entry" or not route_success(record)


PROTOCOLS: dict[str, Protocol] = {
    "0.0.4": Protocol("0.0.4", "Bench2Drive Release 0.0.4 (7ec25d1)", _SKILLS_V003, "failed_past_junction"),
    "0.0.3": Protocol("0.0.3", "Bench2Drive v0.0.3 (c644989)", _SKILLS_V003, "second_entry"),
    "pre-0.0.3": Protocol(
        "pre-0.0.3", "Bench2Drive tools before v0.0.3 (08ebde3)",
        {s: frozenset(_PRE_V003_SPELLINGS.get(t, t) for t in types) for s, types in _SKILLS_V003.items()},
        "second_entry"),
}
DEFAULT_PROTOCOL = "0.0.4"


def route_success(record: RouteRecord) -> bool:
    """Completed or Perfect, with no infraction except minimum-speed ones."""
    if record.status not in SUCCESS_STATUSES:
        return False
    return not any(msgs for kind, msgs in record.infractions.items() if kind != IGNORED_INFRACTION)


def past_junction(record: RouteRecord, junction_completion: float) -> bool:
    """Route completion beyond the junction's (fraction), with no stop-sign and no red-light infraction."""
    return (record.score_route / 100.0 > junction_completion and not record.infractions.get("stop_infraction")
            and not record.infractions.get("red_light"))


def routes_needing_junction(records: list[RouteRecord], protocol: Protocol) -> list[str]:
    """Route ids (numbers) whose Traffic Sign count needs a junction completion under ``protocol``."""
    return [route_number(r.route_id) for r in records if protocol.needs_junction(r)]


def skill_rates(records: list[RouteRecord], junction_completion: Mapping[str, float] | None,
                protocol: Protocol) -> dict[str, float | None]:
    """Skill (and ``Mean``) -> success rate in [0, 1], one record per route.

    A skill with no route is None; so is Traffic Sign when ``junction_completion`` lacks a route that
    needs one (``routes_needing_junction``); the mean is None when any skill is.
    """
    counts = {skill: [0, 0] for skill in SKILL_NAMES}
    traffic_sign_known = True
    for record in records:
        success = route_success(record)
        for skill in SKILL_NAMES:
            if record.scenario_type in protocol.skills[skill]:
                counts[skill][0] += success
                counts[skill][1] += 1
        if not protocol.needs_junction(record):
            continue
        completion = (junction_completion or {}).get(route_number(record.route_id))
        if completion is None:
            traffic_sign_known = False
            continue
        counts[TRAFFIC_SIGN][0] += past_junction(record, completion)
        counts[TRAFFIC_SIGN][1] += protocol.traffic_sign_rule == "second_entry"
    rates: dict[str, float | None] = {s: (n / d if d else None) for s, (n, d) in counts.items()}
    if not traffic_sign_known:
        rates[TRAFFIC_SIGN] = None
    known = [rates[s] for s in SKILL_NAMES]
    rates["Mean"] = None if None in known else sum(known) / len(known)
    return rates
