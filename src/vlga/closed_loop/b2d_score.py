"""``vlga b2d-score RESULT.json...``: Bench2Drive closed-loop metrics in the layout of the paper's Tab. 3 / 4.

The figures follow the official tools of Thinklab-SJTU/Bench2Drive as of Release 0.0.4 (``--protocol
0.0.3`` or ``pre-0.0.3`` reproduce the per-skill rates of the older versions; nothing else changed):

* Driving Score: sum of the records' ``scores.score_composed`` / ``--total-routes`` (220 for
  Bench2Drive-220; a route with no record counts 0), as ``tools/merge_route_json.py``.
* Success Rate (%): successful records (``abilities.route_success``) / ``--total-routes``, as the merge.
* Efficiency, Comfortness (%): ``smoothness.py``, over the same records; Comfortness needs
  ``--metric-dir`` (the folder with one ``<save_name>/metric_info.json`` per route), else ``--``.
* Per-skill success rates (%) and their mean: ``abilities.py``, one record per route. Traffic Sign needs
  ``--junction-completion`` (JSON route id -> fraction) for the routes whose count depends on it (failed
  Traffic Sign routes under 0.0.4, all of them before); without it the cell is ``n/a``.
* Avg. L2 is an open-loop number (nuScenes-style evaluation); pass it with ``--avg-l2`` to fill the column.

Scenario types come from ``--routes`` (the routes XML, e.g. bench2drive220.xml) or, without it, from each
record's ``scenario_name``. A route with more than one record is an error unless ``--duplicates`` names a
policy (``records.py``). A status the leaderboard does not write is warned about and counts as failed.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from vlga.atomic import atomic_write_bytes
from vlga.cli_args import ArgumentParser
from vlga.closed_loop.abilities import (
    DEFAULT_PROTOCOL,
    PROTOCOLS,
    SKILL_NAMES,
    TRAFFIC_SIGN,
    route_success,
    routes_needing_junction,
    skill_rates,
)
from vlga.closed_loop.records import (
    DUPLICATE_POLICIES,
    DuplicatePolicy,
    ResultError,
    load_records,
    read_json,
    resolve_duplicates,
    route_number,
    route_types,
    status_is_known,
)
from vlga.closed_loop.smoothness import comfortness, efficiency

BENCH2DRIVE_ROUTES = 220
TAB3_COLUMNS = ("Avg. L2", "Driving Score", "Success Rate (%)", "Efficiency", "Comfortness")
TAB4_COLUMNS = (*SKILL_NAMES, "Mean")


@dataclass(frozen=True)
class Bench2DriveScores:
    """Every figure of Tab. 3 and Tab. 4 (points / percent, unrounded; None where not computed)."""

    protocol: str
    upstream: str
    routes_evaluated: int
    records: int
    total_routes: int
    tab3: dict[str, float | None]
    tab4: dict[str, float | None]
    #: Routes whose Traffic Sign count needs a junction completion that was not given (Traffic Sign n/a).
    missing_junction: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _junctions(source: str | Path | Mapping[str, float] | None) -> dict[str, float] | None:
    if source is None:
        return None
    data = source if isinstance(source, Mapping) else read_json(Path(source))
    try:
        return {str(k): float(v) for k, v in data.items()}
    except (AttributeError, TypeError, ValueError):
        where = "junction completion" if isinstance(source, Mapping) else source
        raise ResultError(f"{where}: expected a JSON object route id -> completion fraction") from None


def score_results(results: Sequence[str | Path], *, routes: str | Path | None = None,
                  metric_dir: str | Path | None = None,
                  junction_completion: str | Path | Mapping[str, float] | None = None,
                  total_routes: int = BENCH2DRIVE_ROUTES, protocol: str = DEFAULT_PROTOCOL,
                  duplicates: DuplicatePolicy = "error", avg_l2: float | None = None) -> Bench2DriveScores:
    """Leaderboard result files of one evaluation -> Tab. 3 / Tab. 4 figures; ResultError on bad input."""
    if protocol not in PROTOCOLS:
        raise ResultError(f"unknown protocol '{protocol}'; expected one of {', '.join(PROTOCOLS)}")
    if total_routes < 1:
        raise ResultError(f"--total-routes must be >= 1, got {total_routes}")
    rules = PROTOCOLS[protocol]
    records, per_route = resolve_duplicates(
        load_records([Path(p) for p in results], route_types(Path(routes)) if routes else None), duplicates)
    if len(per_route) > total_routes:
        raise ResultError(f"{len(per_route)} routes evaluated but --total-routes is {total_routes}")
    junctions = _junctions(junction_completion)
    missing = [n for n in routes_needing_junction(per_route, rules) if n not in (junctions or {})]
    if junctions is not None and missing:
        where = "junction completion" if isinstance(junction_completion, Mapping) else junction_completion
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise ResultError(f"{where}: no entry for route {missing[0]}{more}, whose Traffic Sign count "
                          f"needs one under protocol {protocol}")
    comfort = comfortness(records, Path(metric_dir)) if metric_dir else None
    rates = skill_rates(per_route, junctions, rules)
    return Bench2DriveScores(
        protocol=protocol, upstream=rules.upstream, routes_evaluated=len(per_route), records=len(records),
        total_routes=total_routes,
        tab3={"Avg. L2": avg_l2,
              "Driving Score": sum(r.score_composed for r in records) / total_routes,
              "Success Rate (%)": 100.0 * sum(map(route_success, records)) / total_routes,
              "Efficiency": efficiency(records),
              "Comfortness": None if comfort is None else 100.0 * comfort},
        tab4={c: None if rates[c] is None else 100.0 * rates[c] for c in TAB4_COLUMNS},
        missing_junction=tuple(missing),
        warnings=tuple(f"route {route_number(r.route_id)} ({r.source}): unknown status '{r.status}', "
                       "counted as failed" for r in records if not status_is_known(r.status)))


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog="vlga b2d-score", description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="+", type=Path, help="leaderboard result JSON(s) of one evaluation")
    p.add_argument("--routes", type=Path, help="routes XML, for route id -> scenario type")
    p.add_argument("--metric-dir", type=Path, help="folder of <save_name>/metric_info.json, for Comfortness")
    p.add_argument("--junction-completion", type=Path, help="JSON route id -> junction completion fraction")
    p.add_argument("--total-routes", type=int, default=BENCH2DRIVE_ROUTES, help="routes in the benchmark")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default=DEFAULT_PROTOCOL,
                   help="version of the official per-skill rules (default: %(default)s)")
    p.add_argument("--duplicates", choices=DUPLICATE_POLICIES[1:],
                   help="a route with several records: keep the last, or count all (the official merge)")
    p.add_argument("--avg-l2", type=float, help="open-loop average L2 (m) for the first Tab. 3 column")
    p.add_argument("--json", type=Path, help="also write every figure (unrounded) to this JSON file")
    p.add_argument("--name", default="VLGA (Ours)", help="method name in the table rows")
    p.add_argument("--force", action="store_true", help="overwrite an existing --json file")
    return p


def _table(name: str, columns: tuple[str, ...], cells: list[str]) -> str:
    widths = [max(len(c), len(v)) for c, v in zip(columns, cells, strict=True)]
    first = max(len("Method"), len(name))
    header = " | ".join(["Method".ljust(first), *(c.rjust(w) for c, w in zip(columns, widths, strict=True))])
    row = " | ".join([name.ljust(first), *(v.rjust(w) for v, w in zip(cells, widths, strict=True))])
    return f"{header}\n{'-' * len(header)}\n{row}"


def format_scores(scores: Bench2DriveScores, name: str = "VLGA (Ours)") -> str:
    """The two tables as printed, two decimals; ``--`` not computed, ``n/a`` missing junction data."""
    def cell(column: str, value: float | None) -> str:
        if value is None:
            return "n/a" if scores.missing_junction and column in (TRAFFIC_SIGN, "Mean") else "--"
        return f"{value:.2f}"

    repeated = f" ({scores.records} records)" if scores.records != scores.routes_evaluated else ""
    lines = [(f"Bench2Drive closed loop, protocol {scores.protocol} ({scores.upstream}): "
              f"{scores.routes_evaluated} of {scores.total_routes} routes evaluated{repeated}"),
             _table(name, TAB3_COLUMNS, [cell(c, v) for c, v in scores.tab3.items()]), "",
             "Per-skill success rate (%)",
             _table(name, TAB4_COLUMNS, [cell(c, v) for c, v in scores.tab4.items()])]
    if scores.missing_junction:
        first, more = scores.missing_junction[0], len(scores.missing_junction) - 1
        lines.append(f"Traffic Sign n/a: route {first}{f' (and {more} more)' if more else ''} needs its junction "
                     "completion; pass --junction-completion JSON (route id -> (index of the first junction "
                     "waypoint + 8) / waypoints).")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print Tab. 3 and Tab. 4 rows (bad or missing input raises; `vlga.cli` prints it as one line)."""
    args = _parser().parse_args(argv)
    if args.json and args.json.resolve() in {p.resolve() for p in args.results}:
        raise ResultError(f"{args.json}: --json would overwrite a result file")
    if args.json and args.json.exists() and not args.force:
        raise ResultError(f"{args.json}: already exists; pass --force to overwrite it")
    scores = score_results(args.results, routes=args.routes, metric_dir=args.metric_dir,
                           junction_completion=args.junction_completion, total_routes=args.total_routes,
                           protocol=args.protocol, duplicates=args.duplicates or "error", avg_l2=args.avg_l2)
    for warning in scores.warnings:
        print(f"vlga b2d-score: warning: {warning}", file=sys.stderr)
    print(format_scores(scores, args.name))
    if args.json:
        atomic_write_bytes(args.json, (json.dumps(scores.to_json(), indent=2) + "\n").encode())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
