"""Closed loop on the embedded routes: the privileged expert, constant velocity and a trained VLGAAgent.

Usage: python benchmarks/closed_loop.py [--routes 20] [--seed 0] [--out runs/closed_loop_benchmark]
                                         [--agent privileged --agent constant-velocity --agent CONFIG.yaml]
                                         [--training-routes]
Each agent drives the same routes (held out from the demo set unless --training-routes, as `vlga drive`) through `vlga drive` into OUT/<agent>/; an agent whose results there are
complete is read back instead of driven again (so a long run can be resumed agent by agent). Prints a table
(Driving Score, Success Rate, route completion, infractions, per-tick run_step latency) and ends with one
`RESULT key=value ...` line.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vlga.data.synth.writer import SynthConfig
from vlga.sim.drive import agent_spec, drive, success

COLUMNS = ("agent", "DS", "SR %", "RC %", "coll veh", "coll ped", "coll layout", "outside m", "blocked", "deviated",
           "timeout", "ticks", "run_step ms p50", "p95")


def _row(name: str, data: dict) -> list:
    records = data["_checkpoint"]["records"]
    n = len(records)

    def count(key: str) -> int:
        return sum(len(r["infractions"][key]) for r in records)

    outside_m = sum(float(r["infractions"]["outside_route_lanes"][0].split(" ")[8])
                    for r in records if r["infractions"]["outside_route_lanes"])
    ms = data["_checkpoint"]["global_record"]["meta"]["run_step_ms"]
    return [name, sum(r["scores"]["score_composed"] for r in records) / n, 100.0 * sum(map(success, records)) / n,
            sum(r["scores"]["score_route"] for r in records) / n, count("collisions_vehicle"),
            count("collisions_pedestrian"), count("collisions_layout"), outside_m, count("vehicle_blocked"),
            count("route_dev"), count("route_timeout"), sum(r["meta"]["ticks"] for r in records), ms["median"],
            ms["p95"]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--routes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keyframes", type=int, default=SynthConfig().keyframes_per_scene)
    parser.add_argument("--out", type=Path, default=Path("runs/closed_loop_benchmark"))
    parser.add_argument("--training-routes", action="store_true", help="the demo set's training scenes")
    parser.add_argument("--agent", action="append", help="privileged | constant-velocity | AGENT_CONFIG.yaml "
                        "(repeatable; default: privileged, constant-velocity, configs/agents/demo_sim.yaml)")
    args = parser.parse_args()
    agents = args.agent or ["privileged", "constant-velocity", "configs/agents/demo_sim.yaml"]
    rows = []
    for agent in agents:
        name = agent_spec(agent).name
        target = args.out / name / "results.json"
        data = json.loads(target.read_text()) if target.exists() else None
        same = data is not None and data["_checkpoint"]["progress"] == [args.routes, args.routes] and \
            data.get("vlga_route_set", {}).get("training_routes") == args.training_routes
        if not same:
            if data is not None:
                raise SystemExit(f"{target}: an unfinished or different run; remove it to drive again")
            data = drive(agent, args.routes, args.seed, args.keyframes, args.out / name,
                         training_routes=args.training_routes)
        rows.append(_row(name, data))
    table = [list(COLUMNS)] + [[row[0]] + [f"{v:.2f}" if isinstance(v, float) else str(v) for v in row[1:]]
                               for row in rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(COLUMNS))]
    print(f"{args.routes} routes, seed {args.seed}, {args.keyframes} keyframes per scene, 20 Hz; "
          f"{data['vlga_route_set']['label']}")
    for line in table:
        print("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)))
    key = {"privileged": "privileged", "constant-velocity": "cv"}
    print(f"RESULT routes={'training' if args.training_routes else 'held_out'} " + " ".join(f"{key.get(r[0], r[0])}_ds={r[1]:.2f} {key.get(r[0], r[0])}_sr={r[2]:.1f} "
                               f"{key.get(r[0], r[0])}_rc={r[3]:.2f} {key.get(r[0], r[0])}_p50_ms={r[12]:.1f} "
                               f"{key.get(r[0], r[0])}_p95_ms={r[13]:.1f}" for r in rows))


if __name__ == "__main__":
    main()
