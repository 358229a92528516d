"""The default synthetic world as the generator wrote it before the opt-in geometry-sensitive world existed
(commit ba95070), for tests/data/test_synth_default.py (run by hand, never in CI).

Every recorded closed-loop figure (``vlga drive`` routes) and demo result rests on these scenes, so the
default path must keep drawing the same random numbers. Recorded: each scene's world parameters (ego script,
agents; exact, they are random draws and plain arithmetic), its road's end point, and the written tables
of a tiny default-world set (ego poses, annotation boxes, scene kinds). Rerunning this on a later commit is
how a deliberate change of the default world is accepted.

Usage: python tests/data/generate_synth_golden.py --out tests/data/golden/synth_default_world.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import tempfile
from pathlib import Path

from vlga.data.synth import SynthConfig, generate
from vlga.data.synth.writer import scene_scenario

#: (seed, keyframes, scenes): ``vlga drive``'s default 20 routes, and the sim tests' seed-3 routes.
WORLDS = ((0, 20, 20), (3, 12, 5))
#: The tiny set whose tables are recorded (default world, small sensors so it writes in about a second).
TABLES_CONFIG = {"num_scenes": 5, "keyframes_per_scene": 3, "val_scenes": 1, "image_hw": (14, 25),
                 "lidar_beams": 2, "lidar_azimuths": 20, "pre_sweeps": 0}


def scene_record(scenario) -> dict:
    return {
        "kind": scenario.kind,
        "ego": dataclasses.asdict(scenario.ego),
        "agents": [dataclasses.asdict(a) for a in scenario.agents],
        "road_points": len(scenario.road.s),
        "road_end_xy": scenario.road.xy[-1].tolist(),
        "road_end_heading": float(scenario.road.heading[-1]),
    }


def tables_record(root: Path) -> dict:
    tables = {n: json.loads((root / "v1.0-mini" / f"{n}.json").read_text())
              for n in ("scene", "ego_pose", "sample_annotation")}
    return {
        "scene": [[r["name"], r["description"]] for r in tables["scene"]],
        "ego_pose": [[r["token"], r["timestamp"], r["translation"], r["rotation"]] for r in tables["ego_pose"]],
        "sample_annotation": [[r["token"], r["translation"], r["size"], r["rotation"]]
                              for r in tables["sample_annotation"]],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            check=True, cwd=Path(__file__).parent).stdout.strip()
    worlds = []
    for seed, keyframes, scenes in WORLDS:
        config = SynthConfig(num_scenes=scenes, keyframes_per_scene=keyframes, seed=seed)
        worlds.append({"seed": seed, "keyframes": keyframes,
                       "scenes": [scene_record(scene_scenario(config, i)) for i in range(scenes)]})
    with tempfile.TemporaryDirectory() as tmp:
        tables = tables_record(generate(Path(tmp) / "set", SynthConfig(**TABLES_CONFIG)))
    out = {"commit": commit, "worlds": worlds, "tables_config": TABLES_CONFIG, "tables": tables}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    main()
