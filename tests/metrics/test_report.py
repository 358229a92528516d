"""planning_table / write_report: Tab. 1 column order, units (m, %), 2 decimals, baseline and per-kind rows,
the JSON layout old readers know plus the new keys, atomic files."""

import csv
import json

import pytest

from vlga.metrics import METRIC_KEYS, planning_table, write_report
from vlga.metrics.report import draw_spread_table, per_kind_table, policy_results


def _metrics(l2_base, col_base):
    values = {}
    for i, h in enumerate(("1s", "2s", "3s", "avg")):
        values[f"L2_{h}"] = l2_base + i * 0.1
        values[f"col_{h}"] = col_base + i * 0.001
    return values


RESULTS = {
    "without ego status": {"stp3": _metrics(0.256, 0.0002), "uniad": _metrics(0.344, 0.00049)},
    "with ego status": {"stp3": _metrics(0.214, 0.0003)},
}


BASELINES = {
    "constant_velocity": {"with ego status": {"stp3": _metrics(0.7, 0.01), "uniad": _metrics(1.4, 0.02)}},
    "standing_still": {"with ego status": {"stp3": _metrics(4.5, 0.0), "uniad": _metrics(6.0, 0.0)}},
}


def _row(table, setting, planner="policy"):
    line = next(line for line in table.splitlines() if line.startswith(f"| {planner} | {setting} |"))
    return [cell.strip() for cell in line.strip("|").split("|")][2:]


def test_table_has_16_columns_in_paper_order_with_units():
    table = planning_table(RESULTS)
    header = [cell.strip() for cell in table.splitlines()[0].strip("|").split("|")]
    assert len(header) == 18 and header[:2] == ["Planner", "Setting"]
    assert header[2] == "ST-P3 L2 (m) 1s" and header[5] == "ST-P3 L2 (m) Avg"
    assert (
        header[6] == "ST-P3 Col (%) 1s"
        and header[10] == "UniAD L2 (m) 1s"
        and header[17] == "UniAD Col (%) Avg"
    )
    # "with ego status" comes first, as in Tab. 1, whatever the dict order
    rows = [line.split("|")[2].strip() for line in table.splitlines()[2:]]
    assert rows == ["with ego status", "without ego status"]


def test_baseline_rows_follow_the_policy_rows():
    table = planning_table(RESULTS, BASELINES)
    labels = [tuple(c.strip() for c in line.split("|")[1:3]) for line in table.splitlines()[2:]]
    assert labels == [("policy", "with ego status"), ("policy", "without ego status"),
                      ("constant velocity", "with ego status"), ("standing still", "with ego status")]
    assert _row(table, "with ego status", "constant velocity")[3] == "1.00"  # 0.7 + 0.3
    assert _row(table, "with ego status", "standing still")[8] == "6.00"


def test_values_are_metres_and_percent_with_two_decimals():
    row = _row(planning_table(RESULTS), "without ego status")
    # L2 0.256 -> 0.26, 0.356 -> 0.36 ...; collision 0.0002 -> 0.02 %, 0.0012 -> 0.12 %, 0.0032 -> 0.32 %
    assert row[:8] == ["0.26", "0.36", "0.46", "0.56", "0.02", "0.12", "0.22", "0.32"]
    assert row[8:] == ["0.34", "0.44", "0.54", "0.64", "0.05", "0.15", "0.25", "0.35"]


def test_missing_protocol_prints_dashes():
    row = _row(planning_table(RESULTS), "with ego status")
    assert row[:4] == ["0.21", "0.31", "0.41", "0.51"] and row[8:] == ["--"] * 8


def test_write_report_writes_json_and_csv(tmp_path):
    json_path, csv_path = write_report(RESULTS, tmp_path / "eval")
    document = json.loads(json_path.read_text())
    assert document["without ego status"]["uniad"]["col_3s"] == pytest.approx(0.00249)
    assert document["per_kind"] is None
    with csv_path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["setting"] for r in rows] == ["with ego status", "without ego status"]
    assert float(rows[1]["uniad_col_3s_pct"]) == pytest.approx(0.249)
    assert float(rows[1]["stp3_L2_avg_m"]) == pytest.approx(0.556)
    assert rows[0]["uniad_L2_1s_m"] == ""
    assert len(rows[0]) == 19 and rows[0]["planner"] == "policy" and rows[0]["kind"] == "all"
    assert sorted(p.name for p in json_path.parent.iterdir()) == [
        "planning_metrics.csv",
        "planning_metrics.json",
    ]


def test_report_with_baselines_and_kinds_keeps_the_policy_layout(tmp_path):
    per_kind = {"policy": {"stop": RESULTS, "swerve": RESULTS}, "constant_velocity": {"stop": BASELINES["constant_velocity"]}}
    json_path, csv_path = write_report(RESULTS, tmp_path, BASELINES, per_kind, samples={"sample_token": []})
    document = json.loads(json_path.read_text())
    # an old reader indexing setting -> protocol -> metric still finds the policy's numbers
    assert document["with ego status"]["stp3"]["L2_1s"] == pytest.approx(0.214)
    assert policy_results(document) == policy_results(RESULTS)
    assert document["constant_velocity"]["with ego status"]["uniad"]["L2_avg"] == pytest.approx(1.7)
    assert document["standing_still"]["with ego status"]["stp3"]["col_1s"] == 0.0
    assert document["per_kind"]["policy"]["swerve"]["without ego status"]["uniad"]["L2_3s"] == pytest.approx(0.544)
    with csv_path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["planner"], r["kind"], r["setting"]) for r in rows] == [
        ("policy", "all", "with ego status"), ("policy", "all", "without ego status"),
        ("constant_velocity", "all", "with ego status"), ("standing_still", "all", "with ego status"),
        ("policy", "stop", "with ego status"), ("policy", "stop", "without ego status"),
        ("constant_velocity", "stop", "with ego status"),
        ("policy", "swerve", "with ego status"), ("policy", "swerve", "without ego status")]
    assert json.loads((tmp_path / "planning_samples.json").read_text()) == {"sample_token": []}
    table = per_kind_table(per_kind)
    lines = table.splitlines()
    assert lines[0].startswith("| Kind | Planner | ST-P3 L2 (m) Avg, with ego status |")
    cv_stop = [c.strip() for c in lines[3].strip("|").split("|")]
    assert cv_stop[:4] == ["stop", "constant velocity", "1.00", "1.30"]  # L2 avg m, col avg %
    assert cv_stop[6:] == ["--"] * 4  # no "without ego status" results for it


def test_bad_results_raise():
    with pytest.raises(ValueError, match="setting"):
        planning_table({"ego": {"stp3": _metrics(0, 0)}})
    with pytest.raises(ValueError, match="protocol"):
        planning_table({"with ego status": {"vad": _metrics(0, 0)}})
    incomplete = {k: v for k, v in _metrics(0, 0).items() if k != METRIC_KEYS[0]}
    with pytest.raises(ValueError, match="lacks"):
        planning_table({"with ego status": {"uniad": incomplete}})


def test_report_of_several_draws_keeps_their_spread(tmp_path):
    spread = {"with ego status": {"stp3": _metrics(0.0123, 0.0005)}}
    json_path, csv_path = write_report(RESULTS, tmp_path, BASELINES, draws={"count": 3, "seed": 7, "std": spread})
    document = json.loads(json_path.read_text())
    assert document["draws"]["count"] == 3 and document["draws"]["seed"] == 7
    assert document["draws"]["std"]["with ego status"]["stp3"]["L2_2s"] == pytest.approx(0.1123)
    assert policy_results(document) == policy_results(RESULTS)  # the mean stays where readers look
    with csv_path.open() as handle:
        rows = list(csv.DictReader(handle))
    (std_row,) = [r for r in rows if r["planner"] == "policy_draw_std"]
    assert float(std_row["stp3_L2_1s_m"]) == pytest.approx(0.0123) and float(std_row["stp3_col_1s_pct"]) == pytest.approx(0.05)
    table = draw_spread_table(spread, 3)
    assert _row(table, "with ego status", "policy, std over 3 draws")[:5] == ["0.012", "0.112", "0.212", "0.312",
                                                                                "0.050"]
    single = json.loads(write_report(RESULTS, tmp_path / "one", draws={"count": 1, "seed": 0, "std": None})[0]
                        .read_text())
    assert single["draws"] == {"count": 1, "seed": 0, "std": None}
