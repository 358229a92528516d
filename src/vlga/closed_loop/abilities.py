"""Bench2Drive's route success and per-skill ("multi-ability") success rates.

Follows ``tools/merge_route_json.py`` and ``tools/ability_benchmark.py`` of Bench2Drive:

* A route succeeds when its status is ``Completed`` or ``Perfect`` and it has no infraction other than
  ``min_speed_infractions``.
* A skill's rate is successes / routes over the routes whose scenario type belongs to it (a type may
  belong to several skills).
* Traffic Sign routes are counted twice, as the official script does: once by plain success, and once by
  "passed the junction": route completion beyond the first junction (plus 8 route points, so the trigger
  volume is behind the ego) with no stop-sign and no red-light infraction. The junction's position along
  the route comes from CARLA's map, so it is an input here (``junction_completion``: route id ->
  fraction); a route without one counts as having passed only if it completed the whole route.
* The mean is over the five skills (over those with evaluated routes, where the official script would
  divide by zero).
"""

from __future__ import annotations

from vlga.closed_loop.records import RouteRecord, route_number

SKILLS: dict[str, frozenset[str]] = {
    "Merging": frozenset({
        "CrossingBicycleFlow", "EnterActorFlow", "HighwayExit", "InterurbanActorFlow", "HighwayCutIn",
        "InterurbanAdvancedActorFlow", "MergerIntoSlowTrafficV2", "MergeIntoSlowTraffic",
        "NonSignalizedJunctionLeftTurn", "NonSignalizedJunctionRightTurn",
        "NonSignalizedJunctionLeftTurnEnterFlow",
        "ParkingExit", "SequentialLaneChange", "SignalizedJunctionLeftTurn", "SignalizedJunctionRightTurn",
        "SignalizedJunctionLeftTurnEnterFlow"}),
    "Overtaking": frozenset({
        "Accident", "AccidentTwoWays", "ConstructionObstacle", "ConstructionObstacleTwoWays",
        "HazardAtSideLaneTwoWays", "HazardAtSideLane", "ParkedObstacleTwoWays", "ParkedObstacle",
        "VehicleOpenDoorTwoWays"}),
    "Emergency Brake": frozenset({
        "BlockedIntersection", "DynamicObjectCrossing", "HardBreakRoute", "OppositeVehicleTakingPriority",
        "OppositeVehicleRunningRedLight", "ParkingCutIn", "PedestrianCrossing", "ParkingCrossingPedestrain",
        "StaticCutIn", "VehicleTurningRoute", "VehicleTurningRoutePedestrian", "ControlLoss"}),
    "Give Way": frozenset({"InvadingTurn", "YieldToEmergencyVehicle"}),
    "Traffic Sign": frozenset({
        "BlockedIntersection", "OppositeVehicleTakingPriority", "OppositeVehicleRunningRedLight",
        "PedestrianCrossing", "VehicleTurningRoute", "VehicleTurningRoutePedestrian", "EnterActorFlow",
        "CrossingBicycleFlow", "NonSignalizedJunctionLeftTurn", "NonSignalizedJunctionRightTurn",
        "NonSignalizedJunctionLeftTurnEnterFlow", "SignalizedJunctionLeftTurn", "SignalizedJunctionRightTurn",
        "SignalizedJunctionLeftTurnEnterFlow", "T_Junction", "VanillaNonSignalizedTurn",
        "VanillaSignalizedTurnEncounterGreenLight", "VanillaSignalizedTurnEncounterRedLight",
        "VanillaNonSignalizedTurnEncouterStopsign"}),
}
#: The spellings above are the official script's, typos included, so published per-skill numbers are
#: reproduced: routes of types it misspells (MergerIntoSlowTraffic, VehicleOpensDoorTwoWays,
#: ParkingCrossingPedestrian, TJunction, VanillaNonSignalizedTurnEncounterStopsign) count in no skill
#: through those entries.
IGNORED_INFRACTION = "min_speed_infractions"
#: Route completion (fraction) a route without a junction entry needs to count as past its junction.
FULL_ROUTE = 1.0 - 1e-9


def route_success(record: RouteRecord) -> bool:
    """Completed or Perfect, with no infraction except minimum-speed ones."""
    if record.status not in ("Completed", "Perfect"):
        return False
    return not any(msgs for kind, msgs in record.infractions.items() if kind != IGNORED_INFRACTION)


def _passed_junction(record: RouteRecord, junction_completion: dict[str, float]) -> bool:
    needed = junction_completion.get(route_number(record.route_id), FULL_ROUTE)
    return (record.score_route / 100.0 > needed and not record.infractions.get("stop_infraction")
            and not record.infractions.get("red_light"))


def skill_rates(records: list[RouteRecord], junction_completion: dict[str, float]) -> dict[str, float | None]:
    """Skill -> success rate in [0, 1] (None when no evaluated route has that skill), plus ``Mean``."""
    counts = {skill: [0, 0] for skill in SKILLS}
    for record in records:
        success = route_success(record)
        for skill, types in SKILLS.items():
            if record.scenario_type in types:
                counts[skill][0] += success
                counts[skill][1] += 1
        if record.scenario_type in SKILLS["Traffic Sign"]:
            counts["Traffic Sign"][0] += _passed_junction(record, junction_completion)
            counts["Traffic Sign"][1] += 1
    rates: dict[str, float | None] = {s: (n / d if d else None) for s, (n, d) in counts.items()}
    known = [r for r in rates.values() if r is not None]
    rates["Mean"] = sum(known) / len(known) if known else None
    return rates
