"""Acceptance: Bench2Drive-format routes with the official split file train from the shipped data config,
only ``root`` pointed at them."""

import csv
import json
import math

from conftest import fast

from vlga.cli import main
from vlga.data.bench2drive.synth import SynthRoute, write_synth_route

#: The zoo's file name (data/splits/ of Bench2DriveZoo); the shipped config names it relative to root.
OFFICIAL_SPLIT = "bench2drive_base_train_val_split.json"


def test_geometry_stage_trains_on_bench2drive_routes_from_the_shipped_config(workdir):
    root = workdir / "bench2drive"
    routes = [SynthRoute(name="v1/Accident_Town03_Route101_Weather3", num_frames=16, speed_mps=5.0,
                         yaw_rate_dps=10.0),
              SynthRoute(name="v1/HardBreakRoute_Town01_Route30_Weather3", num_frames=16, speed_mps=7.0,
                         yaw_rate_dps=-15.0),
              SynthRoute(name="v1/ParkedObstacle_Town10HD_Route372_Weather8", num_frames=16)]
    for route in routes:
        write_synth_route(root, route)
    # Like the official file: val only, so train is every other route folder under root.
    (root / OFFICIAL_SPLIT).write_text(json.dumps({"val": [routes[2].name]}))
    args = ["fit", "--config", "configs/geometry_stage.yaml", "--data", "configs/data/bench2drive.yaml",
            "--data.init_args.root", str(root),
            # Eight loader workers on a 2-core CI machine only add start-up time; the data path is the same.
            "--data.init_args.num_workers", "0", "--data.init_args.persistent_workers", "false",
            *fast("--trainer.max_steps", "1", "--trainer.log_every_n_steps", "1",
                  "--trainer.limit_val_batches", "0")]
    assert main(args) == 0
    metrics = next(workdir.glob("runs/geometry_stage/version_*/metrics.csv"))
    losses = [float(row["train/loss"]) for row in csv.DictReader(metrics.open()) if row.get("train/loss")]
    assert losses and all(math.isfinite(x) for x in losses)
