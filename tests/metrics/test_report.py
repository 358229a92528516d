"""planning_table / write_report: Tab. 1 column order, units (m, %), 2 decimals, atomic files."""

import csv
import json

import pytest

from vlga.metrics import METRIC_KEYS, planning_table, write_report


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


def _row(table, setting):
    line = next(line for line in table.splitlines() if line.startswith(f"| {setting} |"))
    return [cell.strip() for cell in line.strip("|").split("|")][1:]


def test_table_has_16_columns_in_paper_order_with_units():
    table = planning_table(RESULTS)
    header = [cell.strip() for cell in table.splitlines()[0].strip("|").split("|")]
    assert len(header) == 17
    assert header[1] == "ST-P3 L2 (m) 1s" and header[4] == "ST-P3 L2 (m) Avg"
    assert (
        header[5] == "ST-P3 Col (%) 1s"
        and header[9] == "UniAD L2 (m) 1s"
        and header[16] == "UniAD Col (%) Avg"
    )
    # "with ego status" comes first, as in Tab. 1, whatever the dict order
    rows = [line.split("|")[1].strip() for line in table.splitlines()[2:]]
    assert rows == ["with ego status", "without ego status"]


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
    assert json.loads(json_path.read_text())["without ego status"]["uniad"]["col_3s"] == pytest.approx(
        0.00249
    )
    with csv_path.open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["setting"] for r in rows] == ["with ego status", "without ego status"]
    assert float(rows[1]["uniad_col_3s_pct"]) == pytest.approx(0.249)
    assert float(rows[1]["stp3_L2_avg_m"]) == pytest.approx(0.556)
    assert rows[0]["uniad_L2_1s_m"] == ""
    assert len(rows[0]) == 17
    assert sorted(p.name for p in json_path.parent.iterdir()) == [
        "planning_metrics.csv",
        "planning_metrics.json",
    ]


def test_bad_results_raise():
    with pytest.raises(ValueError, match="setting"):
        planning_table({"ego": {"stp3": _metrics(0, 0)}})
    with pytest.raises(ValueError, match="protocol"):
        planning_table({"with ego status": {"vad": _metrics(0, 0)}})
    incomplete = {k: v for k, v in _metrics(0, 0).items() if k != METRIC_KEYS[0]}
    with pytest.raises(ValueError, match="lacks"):
        planning_table({"with ego status": {"uniad": incomplete}})
