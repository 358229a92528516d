"""b2d-score on small result files whose Tab. 3 / Tab. 4 numbers are computed by hand."""

import json
import re

import numpy as np
import pytest

from vlga.closed_loop import b2d_score
from vlga.closed_loop.records import RouteRecord
from vlga.closed_loop.smoothness import route_comfort, route_efficiency

NO_INFRACTIONS = {name: [] for name in (
    "collisions_layout", "collisions_pedestrian", "collisions_vehicle", "red_light", "stop_infraction",
    "outside_route_lanes", "min_speed_infractions", "yield_emergency_vehicle_infractions",
    "scenario_timeouts", "route_dev", "vehicle_blocked", "route_timeout")}


def _record(route, scenario, status, route_pct, composed, save_name, **infractions):
    return {"index": 0, "route_id": f"RouteScenario_{route}_rep0", "scenario_name": f"{scenario}_1",
            "status": status, "save_name": save_name, "num_infractions": 0,
            "infractions": {**NO_INFRACTIONS, **infractions},
            "scores": {"score_route": route_pct, "score_penalty": composed / max(route_pct, 1e-9),
                       "score_composed": composed},
            "meta": {"route_length": 100.0, "duration_game": 10.0, "duration_system": 20.0}}


RECORDS = [
    # Overtaking; success (min-speed messages do not count); efficiency mean(80) with 1500 % dropped.
    _record(1, "Accident", "Completed", 100.0, 100.0, "r1", min_speed_infractions=[
        "Average speed is 80.0% of the surrounding traffic's one",
        "Average speed is 1500.0% of the traffic"]),
    # Emergency Brake; a collision makes it a failure; efficiency mean(120, 100) = 110.
    _record(2, "ParkingCutIn", "Completed", 100.0, 60.0, "r2", collisions_vehicle=["hit"],
            min_speed_infractions=["Average speed is 120.0%", "Average speed is 100.0%"]),
    # Give Way; blocked.
    _record(3, "YieldToEmergencyVehicle", "Failed - Agent got blocked", 30.0, 30.0, "r3",
            vehicle_blocked=["x"]),
    # Merging + Traffic Sign; success, and past its junction (1.0 > 0.6).
    _record(4, "EnterActorFlow", "Perfect", 100.0, 100.0, "r4"),
    # Merging + Traffic Sign; ran a red light: fails both counts.
    _record(5, "SignalizedJunctionLeftTurn", "Completed", 100.0, 70.0, "r5", red_light=["ran it"]),
]


def _rows(text):
    """Data rows of the printed tables -> lists of cells."""
    return [[c.strip() for c in line.split("|")][1:] for line in text.splitlines() if line.startswith("VLGA")]


def _write(tmp_path, records, name="result.json"):
    path = tmp_path / name
    path.write_text(json.dumps({"_checkpoint": {"records": records, "progress": [5, 5]},
                                "entry_status": "Finished"}))
    return path


def _metric_info(path, lat_accel):
    """One route's metric_info.json: heading +x, lateral acceleration per frame along +y (right)."""
    path.mkdir(parents=True)
    frames = {str(i): {"acceleration": [0.0, a, 0.0], "angular_velocity": [0.0, 0.0, 0.0],
                       "forward_vector": [1.0, 0.0, 0.0], "right_vector": [0.0, 1.0, 0.0],
                       "location": [float(i), 0.0, 0.0], "rotation": [0.0, 0.0, 0.0]}
              for i, a in enumerate(lat_accel)}
    (path / "metric_info.json").write_text(json.dumps(frames))


def test_tables_reproduce_hand_computed_scores(tmp_path, capsys):
    result = _write(tmp_path, RECORDS)
    junction = tmp_path / "junction.json"
    junction.write_text(json.dumps({"4": 0.6, "5": 0.6}))
    metrics = tmp_path / "metrics"
    _metric_info(metrics / "r1", np.zeros(45))                        # 2 full segments, both fine -> 1
    _metric_info(metrics / "r2", np.r_[np.zeros(20), np.full(25, 6.0)])  # 6 > 4.89 m/s^2 in segment 2 -> 0.5
    _metric_info(metrics / "r3", np.full(10, 5.0))                     # one short segment, too much -> 0
    _metric_info(metrics / "r4", np.zeros(20))                         # one segment -> 1
    _metric_info(metrics / "r5", np.zeros(40))                         # -> 1
    rc = b2d_score.main([str(result), "--total-routes", "5", "--junction-completion", str(junction),
                         "--metric-dir", str(metrics), "--avg-l2", "0.69"])
    out = capsys.readouterr().out
    assert rc == 0
    tab3, tab4 = _rows(out)
    # DS (100+60+30+100+70)/5; SR 2/5; Efficiency mean(80, 110); Comfortness mean(1, .5, 0, 1, 1).
    assert tab3 == ["0.69", "72.00", "40.00", "95.00", "70.00"]
    # Merging 1/2; Overtaking 1/1; Emergency Brake 0/1; Give Way 0/1;
    # Traffic Sign counts routes 4 and 5 twice: (1 + 1 + 0 + 0) / 4. Mean of the five.
    assert tab4 == ["50.00", "100.00", "0.00", "0.00", "50.00", "40.00"]
    assert "5 of 5 routes" in out


def test_missing_routes_count_zero_and_optional_columns(tmp_path, capsys):
    assert b2d_score.main([str(_write(tmp_path, RECORDS[:1]))]) == 0
    tab3, tab4 = _rows(capsys.readouterr().out)
    assert tab3 == ["--", f"{100 / 220:.2f}", f"{100 / 220:.2f}", "80.00", "--"]
    assert tab4 == ["--", "100.00", "--", "--", "--", "100.00"]


def test_resumed_route_keeps_last_record_across_files(tmp_path, capsys):
    first = _write(tmp_path, [_record(4, "EnterActorFlow", "Failed", 10.0, 10.0, "a")], "a.json")
    second = _write(tmp_path, [RECORDS[3]], "b.json")
    assert b2d_score.main([str(first), str(second), "--total-routes", "1"]) == 0
    assert _rows(capsys.readouterr().out)[0][1] == "100.00"


def test_routes_xml_gives_scenario_types(tmp_path, capsys):
    xml = tmp_path / "routes.xml"
    xml.write_text('<routes><route id="1" town="Town12"><scenarios>'
                   '<scenario name="x_1" type="HardBreakRoute"/></scenarios></route></routes>')
    result = _write(tmp_path, RECORDS[:1])
    assert b2d_score.main([str(result), "--routes", str(xml), "--total-routes", "1"]) == 0
    tab4 = _rows(capsys.readouterr().out)[1]
    assert tab4[2] == "100.00" and tab4[1] == "--"  # now an Emergency Brake route, not Overtaking


@pytest.mark.parametrize("content, message", [
    (None, r"missing\.json: file not found"),
    ("{not json", r"bad\.json: not valid JSON"),
    ('{"records": []}', r"bad\.json: no '_checkpoint\.records' list"),
    ('{"_checkpoint": {"records": [{"route_id": "RouteScenario_1_rep0"}]}}',
     r"records\[0\]: malformed record"),
])
def test_bad_inputs_are_one_line_errors(tmp_path, capsys, content, message):
    path = tmp_path / ("missing.json" if content is None else "bad.json")
    if content is not None:
        path.write_text(content)
    assert b2d_score.main([str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.count("\n") == 1


def test_missing_metric_info_is_reported(tmp_path, capsys):
    assert b2d_score.main([str(_write(tmp_path, RECORDS[:1])), "--metric-dir", str(tmp_path / "none")]) == 2
    assert "r1/metric_info.json: file not found" in capsys.readouterr().err


def test_efficiency_and_comfort_units(tmp_path):
    record = RouteRecord("RouteScenario_1_rep0", "Accident", "Completed", 100.0, 100.0,
                         {"min_speed_infractions": ["speed 50% of traffic"]}, None)
    assert route_efficiency(record) == 50.0
    _metric_info(tmp_path / "r", np.full(30, 4.0))  # 4.0 < 4.89: the single full segment is comfortable
    assert route_comfort(tmp_path / "r" / "metric_info.json") == 1.0
