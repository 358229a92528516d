"""``vlga b2d-score RESULT.json...``: Bench2Drive closed-loop metrics in the layout of the paper's Tab. 3 / 4.

What is computed from what:

* Driving Score: sum of the routes' ``scores.score_composed`` / ``--total-routes`` (220 for
  Bench2Drive-220; a route with no record counts 0), as ``tools/merge_route_json.py``.
* Success Rate (%): successful routes / ``--total-routes`` (``abilities.route_success``).
* Efficiency, Comfortness: see ``smoothness.py``; Comfortness needs ``--metric-dir`` (the folder with one
  ``<save_name>/metric_info.json`` per route), otherwise it prints ``--``.
* Per-skill success rates (%): see ``abilities.py``; ``--junction-completion`` (JSON route id -> fraction
  of the route before its first junction, +8 points, as ``tools/ability_benchmark.py`` derives it from
  CARLA's map) makes Traffic Sign exact, otherwise it is a lower bound.
* Avg. L2 is an open-loop number (nuScenes-style evaluation); pass it with ``--avg-l2`` to fill the column.

Scenario types come from ``--routes`` (the routes XML, e.g. bench2drive220.xml) or, without it, from each
record's ``scenario_name``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlga.closed_loop.abilities import SKILLS, route_success, skill_rates
from vlga.closed_loop.records import ResultError, load_records, read_json, route_types
from vlga.closed_loop.smoothness import comfortness, efficiency

BENCH2DRIVE_ROUTES = 220
TAB3_COLUMNS = ("Avg. L2", "Driving Score", "Success Rate (%)", "Efficiency", "Comfortness")
TAB4_COLUMNS = (*SKILLS, "Mean")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vlga b2d-score", description=__doc__.split("\n\n")[0])
    p.add_argument("results", nargs="+", type=Path, help="leaderboard result JSON(s) of one evaluation")
    p.add_argument("--routes", type=Path, help="routes XML, for route id -> scenario type")
    p.add_argument("--metric-dir", type=Path, help="folder of <save_name>/metric_info.json, for Comfortness")
    p.add_argument("--junction-completion", type=Path, help="JSON route id -> junction completion fraction")
    p.add_argument("--total-routes", type=int, default=BENCH2DRIVE_ROUTES, help="routes in the benchmark")
    p.add_argument("--avg-l2", type=float, help="open-loop average L2 (m) for the first Tab. 3 column")
    p.add_argument("--name", default="VLGA (Ours)", help="method name in the table rows")
    return p


def _table(name: str, columns: tuple[str, ...], values: list[float | None]) -> str:
    cells = ["--" if v is None else f"{v:.2f}" for v in values]
    widths = [max(len(c), len(v)) for c, v in zip(columns, cells, strict=True)]
    first = max(len("Method"), len(name))
    header = " | ".join(["Method".ljust(first), *(c.rjust(w) for c, w in zip(columns, widths, strict=True))])
    row = " | ".join([name.ljust(first), *(v.rjust(w) for v, w in zip(cells, widths, strict=True))])
    return f"{header}\n{'-' * len(header)}\n{row}"


def _junctions(path: Path | None) -> dict[str, float]:
    if path is None:
        return {}
    data = read_json(path)
    try:
        return {str(k): float(v) for k, v in data.items()}
    except (AttributeError, TypeError, ValueError):
        raise ResultError(f"{path}: expected a JSON object route id -> completion fraction") from None


def main(argv: list[str] | None = None) -> int:
    """Print Tab. 3 and Tab. 4 rows; 0 on success, 2 (one-line error on stderr) on bad or missing input."""
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a usage error argparse has already printed
        return int(exc.code or 0)
    try:
        if args.total_routes < 1:
            raise ResultError(f"--total-routes must be >= 1, got {args.total_routes}")
        records = load_records(args.results, route_types(args.routes) if args.routes else None)
        if len(records) > args.total_routes:
            raise ResultError(f"{len(records)} routes evaluated but --total-routes is {args.total_routes}")
        junctions = _junctions(args.junction_completion)
        comfort = comfortness(records, args.metric_dir) if args.metric_dir else None
    except ResultError as exc:
        print(f"vlga b2d-score: {exc}", file=sys.stderr)
        return 2
    driving_score = sum(r.score_composed for r in records) / args.total_routes
    success_rate = 100.0 * sum(map(route_success, records)) / args.total_routes
    rates = skill_rates(records, junctions)
    print(f"Bench2Drive closed loop: {len(records)} of {args.total_routes} routes evaluated")
    print(_table(args.name, TAB3_COLUMNS, [args.avg_l2, driving_score, success_rate, efficiency(records),
                                           None if comfort is None else 100.0 * comfort]))
    print()
    print("Per-skill success rate (%)")
    skills = [None if rates[c] is None else 100.0 * rates[c] for c in TAB4_COLUMNS]
    print(_table(args.name, TAB4_COLUMNS, skills))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
