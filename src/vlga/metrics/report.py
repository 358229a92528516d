"""Tab. 1 layout of the paper: one row per planner and ego-status setting, ST-P3 then UniAD, L2 (m) then
collision (%); the policy's rows first, then the reference planners' on the same samples (constant velocity,
standing still), so a table shows at a glance whether the policy learned anything.

``results`` maps setting ("with ego status" / "without ego status") → protocol ("stp3" / "uniad") →
``PlanningMetrics.compute()`` dict (collision as a fraction). A protocol left out prints "--", as in
the paper. ``baselines`` maps a reference planner's key (``vlga.metrics.evaluation.PLANNERS``) to its results.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping
from pathlib import Path

from vlga.atomic import atomic_write_bytes
from vlga.metrics.evaluation import PLANNER_LABELS
from vlga.metrics.planning import METRIC_KEYS, SETTINGS

TABLE_PROTOCOLS = (("stp3", "ST-P3"), ("uniad", "UniAD"))
HORIZONS = (("1s", "1s"), ("2s", "2s"), ("3s", "3s"), ("avg", "Avg"))
QUANTITIES = (("L2", "L2 (m)", 1.0, "m"), ("col", "Col (%)", 100.0, "pct"))
MISSING = "--"

Results = Mapping[str, Mapping[str, Mapping[str, float]]]


def table_columns() -> list[tuple[str, str, str, float]]:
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
        for protocol, key, _, scale in table_columns()
    ]


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table: header line, separator, one line per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def column_names() -> list[str]:
    """The 16 Tab. 1 column names, in order."""
    return [name for _, _, name, _ in table_columns()]


def display_values(per_protocol: Mapping[str, Mapping[str, float]]) -> list[float | None]:
    """One setting's 16 values in display units (m, %), None where its protocol is absent."""
    return _row_values(_validated({SETTINGS[0]: per_protocol})[SETTINGS[0]])


def _planner_rows(results: Results, baselines: Mapping[str, Results] | None):
    """(planner label, setting, validated per-protocol metrics): the policy first, then each baseline."""
    for planner, res in [("policy", results), *(baselines or {}).items()]:
        for setting, per_protocol in _validated(res).items():
            yield PLANNER_LABELS.get(planner, planner), setting, per_protocol


def planning_table(results: Results, baselines: Mapping[str, Results] | None = None) -> str:
    """Markdown table: "Planner", "Setting", then the 16 Tab. 1 columns, 2 decimals (L2 in m, collision in %)."""
    rows = [[planner, setting, *(MISSING if v is None else f"{v:.2f}" for v in _row_values(per_protocol))]
            for planner, setting, per_protocol in _planner_rows(results, baselines)]
    return markdown_table(["Planner", "Setting", *column_names()], rows)


def draw_spread_table(std: Results, draws: int) -> str:
    """Markdown table of the policy's spread over its draws: per setting the std (ddof 1) over ``draws`` plans of
    each sample of every Tab. 1 column, 3 decimals (L2 in m, collision in %)."""
    rows = [[f"policy, std over {draws} draws", setting,
             *(MISSING if v is None else f"{v:.3f}" for v in _row_values(per_protocol))]
            for setting, per_protocol in _validated(std).items()]
    return markdown_table(["Planner", "Setting", *column_names()], rows)


#: The per-kind table's columns per setting: (protocol, metric key, label, scale to display unit).
KIND_COLUMNS = (("stp3", "L2_avg", "ST-P3 L2 (m) Avg", 1.0), ("stp3", "col_avg", "ST-P3 Col (%) Avg", 100.0),
                ("uniad", "L2_avg", "UniAD L2 (m) Avg", 1.0), ("uniad", "col_avg", "UniAD Col (%) Avg", 100.0))


def per_kind_table(per_kind: Mapping[str, Mapping[str, Results]]) -> str:
    """Markdown table of planner -> kind -> results: one row per kind and planner, the averages of each setting."""
    settings = [s for s in SETTINGS if any(s in res for per in per_kind.values() for res in per.values())]
    header = ["Kind", "Planner", *(f"{label}, {setting}" for setting in settings for _, _, label, _ in KIND_COLUMNS)]
    kinds = sorted({kind for per in per_kind.values() for kind in per})
    rows = []
    for kind in kinds:
        for planner, per in per_kind.items():
            if kind not in per:
                continue
            res = per[kind]
            rows.append([kind, PLANNER_LABELS.get(planner, planner), *(
                f"{res[setting][protocol][key] * scale:.2f}" if setting in res and protocol in res[setting] else MISSING
                for setting in settings for protocol, key, _, scale in KIND_COLUMNS)])
    return markdown_table(header, rows)


def write_report(results: Results, directory: str | os.PathLike, baselines: Mapping[str, Results] | None = None,
                 per_kind: Mapping[str, Mapping[str, Results]] | None = None,
                 samples: Mapping | None = None, draws: Mapping | None = None) -> tuple[Path, Path]:
    """Write planning_metrics.json and planning_metrics.csv (m, %); with ``samples`` (an Evaluation's JSON)
    also planning_samples.json, the per-sample errors every figure is computed from.

    The JSON keeps the policy's results at the top level (setting → protocol → metric, collision as fractions;
    with several draws per sample their mean) and adds each baseline under its planner key
    (``constant_velocity``, ``standing_still``: same layout), ``per_kind`` (planner → kind → the same layout;
    null when the data name no scenario kinds) and, given ``draws`` ({"count": K, "seed": the noise key's
    seed, "std": the std over the K draws in the policy's layout, or None for one draw}), ``draws``. The CSV
    has the policy's rows first (``setting`` then the 16 columns), then the baselines', the per-kind rows and
    the draws' std (planner ``policy_draw_std``), told apart by its last two columns, ``planner`` and ``kind``
    (``all`` over every sample).
    """
    clean = _validated(results)
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path, csv_path = out_dir / "planning_metrics.json", out_dir / "planning_metrics.csv"

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["setting", *_csv_names(), "planner", "kind"])
    spread = draws.get("std") if draws else None
    groups = [("all", results, {**(baselines or {}), **({"policy_draw_std": spread} if spread else {})})]
    for kind in sorted({k for per in (per_kind or {}).values() for k in per}):
        per = {p: v[kind] for p, v in (per_kind or {}).items() if kind in v}
        groups.append((kind, per.get("policy"), {p: v for p, v in per.items() if p != "policy"}))
    for kind, policy, others in groups:
        for planner, res in [("policy", policy), *others.items()]:
            for setting, per_protocol in _validated(res).items() if res else ():
                writer.writerow([setting, *("" if v is None else repr(v) for v in _row_values(per_protocol)),
                                 planner, kind])

    document: dict = dict(clean)
    for planner, res in (baselines or {}).items():
        if planner in SETTINGS or planner in ("per_kind", "policy", "draws"):
            raise ValueError(f"baseline name {planner!r} collides with a report key")
        document[planner] = _validated(res)
    document["per_kind"] = None if per_kind is None else \
        {p: {k: _validated(r) for k, r in per.items()} for p, per in per_kind.items()}
    if draws is not None:
        document["draws"] = {"count": int(draws["count"]), "seed": int(draws["seed"]),
                             "std": None if spread is None else _validated(spread)}
    atomic_write_bytes(json_path, (json.dumps(document, indent=2, sort_keys=False) + "\n").encode())
    atomic_write_bytes(csv_path, buffer.getvalue().encode())
    if samples is not None:
        atomic_write_bytes(out_dir / "planning_samples.json", (json.dumps(samples) + "\n").encode())
    return json_path, csv_path


def policy_results(report: Mapping) -> Results:
    """The policy's part of a planning_metrics.json document (its setting keys), as older versions wrote it."""
    return _validated({k: v for k, v in report.items() if k in SETTINGS})
