"""Tab. 1 layout of the paper: one row per ego-status setting, ST-P3 then UniAD, L2 (m) then collision (%).

``results`` maps setting ("with ego status" / "without ego status") → protocol ("stp3" / "uniad") →
``PlanningMetrics.compute()`` dict (collision as a fraction). A protocol left out prints "--", as in
the paper.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path

from vlga.atomic import atomic_write_bytes
from vlga.metrics.planning import METRIC_KEYS

SETTINGS = ("with ego status", "without ego status")
TABLE_PROTOCOLS = (("stp3", "ST-P3"), ("uniad", "UniAD"))
HORIZONS = (("1s", "1s"), ("2s", "2s"), ("3s", "3s"), ("avg", "Avg"))
QUANTITIES = (("L2", "L2 (m)", 1.0, "m"), ("col", "Col (%)", 100.0, "pct"))
MISSING = "--"

Results = Mapping[str, Mapping[str, Mapping[str, float]]]


def _columns() -> list[tuple[str, str, str, float]]:
    """The 16 columns as (protocol, metric key, display name, scale to display unit), in Tab. 1 order."""
    return [
        (protocol, f"{quantity}_{horizon}", f"{label} {quantity_label} {horizon_label}", scale)
        for protocol, label in TABLE_PROTOCOLS
        for quantity, quantity_label, scale, _ in QUANTITIES
        for horizon, horizon_label in HORIZONS
    ]


def _csv_names() -> list[str]:
    return [
        f"{protocol}_{quantity}_{horizon}_{unit}"
        for protocol, _ in TABLE_PROTOCOLS
        for quantity, _, _, unit in QUANTITIES
        for horizon, _ in HORIZONS
    ]


def _validated(results: Results) -> dict[str, dict[str, dict[str, float]]]:
    """Float copy of results in SETTINGS order; raises on an unknown setting/protocol or a missing metric."""
    if not isinstance(results, Mapping) or not results:
        raise ValueError("results must be a non-empty mapping setting -> protocol -> metrics")
    clean: dict[str, dict[str, dict[str, float]]] = {}
    for setting in results:
        if setting not in SETTINGS:
            raise ValueError(f"results has unknown setting {setting!r}; expected one of {SETTINGS}")
    for setting in (s for s in SETTINGS if s in results):
        clean[setting] = {}
        for protocol, metrics in results[setting].items():
            if protocol not in dict(TABLE_PROTOCOLS):
                raise ValueError(f"results[{setting!r}] has unknown protocol {protocol!r}")
            missing = [key for key in METRIC_KEYS if key not in metrics]
            if missing:
                raise ValueError(f"results[{setting!r}][{protocol!r}] lacks {missing}")
            clean[setting][protocol] = {key: float(metrics[key]) for key in METRIC_KEYS}
    return clean


def _row_values(per_protocol: Mapping[str, Mapping[str, float]]) -> list[float | None]:
    """The 16 values of one setting in display units (m, %), None where the protocol is absent."""
    return [
        per_protocol[protocol][key] * scale if protocol in per_protocol else None
        for protocol, key, _, scale in _columns()
    ]


def planning_table(results: Results) -> str:
    """Markdown table: "Setting" then the 16 Tab. 1 columns, 2 decimals (L2 in m, collision in %)."""
    clean = _validated(results)
    header = ["Setting"] + [name for _, _, name, _ in _columns()]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for setting, per_protocol in clean.items():
        cells = [MISSING if v is None else f"{v:.2f}" for v in _row_values(per_protocol)]
        lines.append("| " + " | ".join([setting, *cells]) + " |")
    return "\n".join(lines) + "\n"


def write_report(results: Results, directory: str | os.PathLike) -> tuple[Path, Path]:
    """Write planning_metrics.json (as given, collision as fractions) and planning_metrics.csv (m, %)."""
    clean = _validated(results)
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path, csv_path = out_dir / "planning_metrics.json", out_dir / "planning_metrics.csv"

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["setting", *_csv_names()])
    for setting, per_protocol in clean.items():
        writer.writerow([setting, *("" if v is None else repr(v) for v in _row_values(per_protocol))])

    atomic_write_bytes(json_path, (json.dumps(clean, indent=2, sort_keys=False) + "\n").encode())
    atomic_write_bytes(csv_path, buffer.getvalue().encode())
    return json_path, csv_path
