"""b2d-score on small result files whose Tab. 3 / Tab. 4 numbers are derived by hand from the official rules."""

import json
import re

import numpy as np
import pytest

from vlga.cli import main as cli_main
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
    # Skills without an evaluated route (the official script divides by zero there) and hence the mean.
    assert tab4 == ["--", "100.00", "--", "--", "--", "--"]


def _scores(tmp_path, records, junctions=None, **kwargs):
    """score_results on one file of ``records``; ``junctions``: route number -> junction completion."""
    path = _write(tmp_path, records, f"r{len(list(tmp_path.iterdir()))}.json")
    if junctions is not None:
        kwargs["junction_completion"] = {str(k): v for k, v in junctions.items()}
    return b2d_score.score_results([path], total_routes=len(records), **kwargs)


def test_success_needs_completed_or_perfect_and_no_infraction_but_min_speed(tmp_path):
    records = [
        _record(1, "Accident", "Completed", 100.0, 100.0, "a", min_speed_infractions=["speed 50% of it"]),
        _record(2, "Accident", "Completed", 100.0, 90.0, "b", outside_route_lanes=["went outside"]),
        _record(3, "Accident", "Failed", 100.0, 100.0, "c"),
        _record(4, "Accident", "Perfect", 100.0, 100.0, "d"),
    ]
    scores = _scores(tmp_path, records)
    assert scores.tab3["Success Rate (%)"] == 50.0  # routes 1 and 4
    assert scores.tab4["Overtaking"] == 50.0


# Traffic Sign routes: (route, type, status, route completion %, junction completion, infractions).
TRAFFIC_SIGN = [
    (1, "VanillaNonSignalizedTurn", "Perfect", 100.0, 0.5, {}),                  # success, past
    (2, "T_Junction", "Failed - Agent got blocked", 70.0, 0.5, {}),              # failed, past
    (3, "T_Junction", "Failed - Agent got blocked", 40.0, 0.5, {}),              # failed, not past
    (4, "VanillaSignalizedTurnEncounterRedLight", "Failed", 80.0, 0.5, {"red_light": ["ran it"]}),  # not past
    (5, "VanillaSignalizedTurnEncounterGreenLight", "Perfect", 100.0, 1.05, {}),  # success; (k+8)/n > 1
    (6, "T_Junction", "Failed", 50.0, 0.5, {}),                                  # 0.5 > 0.5 is false
    (7, "VanillaNonSignalizedTurnEncounterStopsign", "Failed", 90.0, 0.3, {"stop_infraction": ["ran it"]}),
]


@pytest.mark.parametrize("protocol, expected", [
    # 0.0.4: successes (1, 5) plus failed routes past their junction (2), over the 7 routes.
    ("0.0.4", 100 * 3 / 7),
    # 0.0.3: successes 2 of 7, plus a second entry per route: past its junction 1, 2 of 7.
    ("0.0.3", 100 * (2 + 2) / 14),
    # pre-0.0.3: route 7's type is misspelled in the skill list, so only routes 1-6: (2 + 2) / 12.
    ("pre-0.0.3", 100 * (2 + 2) / 12),
])
def test_traffic_sign_rule_of_each_protocol(tmp_path, protocol, expected):
    records = [_record(n, t, st, pct, pct, str(n), **inf) for n, t, st, pct, _, inf in TRAFFIC_SIGN]
    junctions = {n: jc for n, _, _, _, jc, _ in TRAFFIC_SIGN}
    scores = _scores(tmp_path, records, junctions, protocol=protocol)
    assert scores.tab4["Traffic Sign"] == pytest.approx(expected, rel=1e-12)
    assert scores.protocol == protocol


def test_scenario_type_spellings_of_each_protocol(tmp_path):
    # One Perfect route of each type the pre-0.0.3 script misspelled, one failed route per skill, and a
    # Perfect Give Way route; junction completion 0.5 everywhere.
    records = [_record(n, t, "Perfect", 100.0, 100.0, str(n)) for n, t in enumerate([
        "MergerIntoSlowTraffic", "VehicleOpensDoorTwoWays", "ParkingCrossingPedestrian",
        "VanillaNonSignalizedTurnEncounterStopsign", "InvadingTurn"])]
    records += [_record(n, t, "Failed", 30.0, 30.0, str(n)) for n, t in enumerate(
        ["HighwayExit", "Accident", "HardBreakRoute", "T_Junction"], start=10)]
    junctions = {3: 0.5, 13: 0.5}
    by_protocol = {p: _scores(tmp_path, records, junctions, protocol=p).tab4 for p in b2d_score.PROTOCOLS}
    # 0.0.4: each skill 1 of 2, Give Way 1 of 1; Traffic Sign: route 3 succeeds, route 13 is not past.
    assert by_protocol["0.0.4"] == pytest.approx({
        "Merging": 50.0, "Overtaking": 50.0, "Emergency Brake": 50.0, "Give Way": 100.0, "Traffic Sign": 50.0,
        "Mean": 60.0})
    # 0.0.3: same spellings; Traffic Sign (1 + 0 first entries, 1 + 0 past-junction entries) / 4.
    assert by_protocol["0.0.3"] == by_protocol["0.0.4"]
    # pre-0.0.3: the four misspelled routes count nowhere; Traffic Sign is route 13 twice: 0 / 2.
    assert by_protocol["pre-0.0.3"] == pytest.approx({
        "Merging": 0.0, "Overtaking": 0.0, "Emergency Brake": 0.0, "Give Way": 100.0, "Traffic Sign": 0.0,
        "Mean": 20.0})


def test_printed_table_names_the_protocol(tmp_path, capsys):
    result = str(_write(tmp_path, RECORDS[:1]))
    assert b2d_score.main([result]) == 0
    assert "protocol 0.0.4 (Bench2Drive Release 0.0.4" in capsys.readouterr().out
    assert b2d_score.main([result, "--protocol", "pre-0.0.3"]) == 0
    assert "protocol pre-0.0.3 (Bench2Drive tools before v0.0.3" in capsys.readouterr().out
    assert cli_main(["b2d-score", result, "--protocol", "0.0.5"]) == 2
    assert "invalid choice: '0.0.5'" in capsys.readouterr().err


def test_traffic_sign_is_na_without_junction_data(tmp_path, capsys):
    failed = _record(5, "T_Junction", "Failed", 70.0, 70.0, "r5")
    perfect = _record(6, "T_Junction", "Perfect", 100.0, 100.0, "r6")
    result = str(_write(tmp_path, [failed, perfect, RECORDS[0]]))
    assert b2d_score.main([result, "--total-routes", "3"]) == 0
    out = capsys.readouterr().out
    assert _rows(out)[1][4:] == ["n/a", "n/a"]
    note = [line for line in out.splitlines() if line.startswith("Traffic Sign n/a")]
    assert len(note) == 1 and "route 5 needs" in note[0] and "--junction-completion" in note[0]
    # Under 0.0.4 a route that succeeded needs no junction data: 1 of 1.
    assert _scores(tmp_path, [perfect]).tab4["Traffic Sign"] == 100.0
    # Before 0.0.4 every Traffic Sign route adds a junction entry, so it needs one too.
    assert _scores(tmp_path, [perfect], protocol="0.0.3").missing_junction == ("6",)


def test_junction_data_without_a_needed_route_is_an_error(tmp_path, capsys):
    result = _write(tmp_path, [_record(5, "T_Junction", "Failed", 70.0, 70.0, "r5")])
    junction = tmp_path / "junction.json"
    junction.write_text(json.dumps({"6": 0.5}))
    assert cli_main(["b2d-score", str(result), "--junction-completion", str(junction)]) == 2
    err = capsys.readouterr().err
    assert "junction.json: no entry for route 5" in err and err.count("\n") == 1


def test_unknown_status_warns_and_counts_as_failed(tmp_path, capsys):
    records = [_record(7, "Accident", "completed", 100.0, 100.0, "r7"),
               _record(8, "Accident", "Failed - Agent got blocked", 50.0, 50.0, "r8")]
    result = _write(tmp_path, records)
    assert b2d_score.main([str(result), "--total-routes", "2"]) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        f"vlga b2d-score: warning: route 7 ({result}): unknown status 'completed', counted as failed"]
    tab3, tab4 = _rows(captured.out)
    assert tab3[1:3] == ["75.00", "0.00"] and tab4[1] == "0.00"


def test_duplicate_route_is_an_error_naming_route_and_files(tmp_path, capsys):
    first = _write(tmp_path, [_record(4, "EnterActorFlow", "Failed", 10.0, 10.0, "a"), RECORDS[0]], "a.json")
    second = _write(tmp_path, [RECORDS[3]], "b.json")
    assert cli_main(["b2d-score", str(first), str(second)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "route 4 has 2 records" in err
    assert f"{first}, {second}" in err and "--duplicates" in err


def test_duplicates_last_keeps_the_last_record(tmp_path, capsys):
    first = _write(tmp_path, [_record(4, "EnterActorFlow", "Failed", 10.0, 10.0, "a")], "a.json")
    second = _write(tmp_path, [RECORDS[3]], "b.json")
    assert b2d_score.main([str(first), str(second), "--total-routes", "1", "--duplicates", "last"]) == 0
    assert _rows(capsys.readouterr().out)[0][1] == "100.00"


def test_duplicates_all_is_the_official_merge(tmp_path):
    failed = _record(4, "EnterActorFlow", "Failed", 10.0, 10.0, "a")
    perfect = RECORDS[3]  # route 4, Perfect, rep0
    a, b = _write(tmp_path, [failed], "a.json"), _write(tmp_path, [perfect], "b.json")
    scores = b2d_score.score_results([a, b], total_routes=2, duplicates="all",
                                     junction_completion={"4": 0.5})
    # The merge keeps both records: DS (10 + 100) / 2, SR 1 / 2, and counts 2 records of 1 route.
    assert scores.tab3["Driving Score"] == 55.0 and scores.tab3["Success Rate (%)"] == 50.0
    assert (scores.records, scores.routes_evaluated) == (2, 1)
    # The skills read the first record of the merged list sorted by route_id, descending: equal ids keep
    # the files' order, so a.json's failed record (10 % < junction at 50 %) ...
    assert scores.tab4["Merging"] == 0.0 and scores.tab4["Traffic Sign"] == 0.0
    # ... unless b.json's is a later repetition (rep1 sorts first).
    c = _write(tmp_path, [{**perfect, "route_id": "RouteScenario_4_rep1"}], "c.json")
    scores = b2d_score.score_results([a, c], total_routes=2, duplicates="all")
    assert scores.tab4["Merging"] == 100.0 and scores.tab4["Traffic Sign"] == 100.0


def test_json_has_every_figure_unrounded(tmp_path, capsys):
    records = [RECORDS[0], RECORDS[1], _record(9, "Accident", "Failed", 0.0, 0.0, "r9")]
    result = _write(tmp_path, records)
    out = tmp_path / "scores.json"
    assert b2d_score.main([str(result), "--total-routes", "3", "--json", str(out), "--avg-l2", "0.5"]) == 0
    capsys.readouterr()
    data = json.loads(out.read_text())
    assert data["protocol"] == "0.0.4" and (data["routes_evaluated"], data["total_routes"]) == (3, 3)
    # DS (100 + 60 + 0) / 3, SR 1 / 3, Efficiency mean(80, 110); Overtaking 1 of 2, Emergency Brake 0 of 1.
    assert data["tab3"] == {"Avg. L2": 0.5, "Driving Score": 160 / 3, "Success Rate (%)": 100 / 3,
                            "Efficiency": 95.0, "Comfortness": None}
    assert data["tab4"] == {"Merging": None, "Overtaking": 50.0, "Emergency Brake": 0.0, "Give Way": None,
                            "Traffic Sign": None, "Mean": None}
    assert cli_main(["b2d-score", str(result), "--json", str(result)]) == 2  # never over a result file
    assert "would overwrite a result file" in capsys.readouterr().err
    assert json.loads(result.read_text())["_checkpoint"]["records"][0]["route_id"] == "RouteScenario_1_rep0"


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
    assert cli_main(["b2d-score", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and err.count("\n") == 1


def test_missing_metric_info_is_reported(tmp_path, capsys):
    assert cli_main(["b2d-score", str(_write(tmp_path, RECORDS[:1])), "--metric-dir", str(tmp_path / "none")]) == 2
    assert "r1/metric_info.json: file not found" in capsys.readouterr().err


def test_efficiency_and_comfort_units(tmp_path):
    record = RouteRecord("RouteScenario_1_rep0", "Accident", "Completed", 100.0, 100.0,
                         {"min_speed_infractions": ["speed 50% of traffic"]}, None)
    assert route_efficiency(record) == 50.0
    _metric_info(tmp_path / "r", np.full(30, 4.0))  # 4.0 < 4.89: the single full segment is comfortable
    assert route_comfort(tmp_path / "r" / "metric_info.json") == 1.0


def test_comfort_reads_frames_in_file_order(tmp_path):
    # Calm frames carry the even keys and come first in the file, frames over the 4.89 m/s^2 lateral bound
    # the odd keys: in file order the two 20-frame segments are one calm, one not (0.5); sorting the keys
    # would put excess in both (0.0).
    frame = {"angular_velocity": [0.0, 0.0, 0.0], "forward_vector": [1.0, 0.0, 0.0],
             "right_vector": [0.0, 1.0, 0.0], "location": [0.0, 0.0, 0.0], "rotation": [0.0, 0.0, 0.0]}
    frames = {str(2 * i): {**frame, "acceleration": [0.0, 0.0, 0.0]} for i in range(20)}
    frames |= {str(2 * i + 1): {**frame, "acceleration": [0.0, 6.0, 0.0]} for i in range(20)}
    (tmp_path / "metric_info.json").write_text(json.dumps(frames))
    assert route_comfort(tmp_path / "metric_info.json") == 0.5
