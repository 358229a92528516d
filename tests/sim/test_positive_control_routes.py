"""Closed loop in the positive-control world (configs/positive_control.yaml): the debris is an obstacle the
world stops the ego at and the criteria count as a layout collision; it never moves, so a route that halts
behind it ends blocked; `vlga drive --world` drives that world's held-out scenes."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_criteria import scripted

from vlga.cli import main
from vlga.config import read_yaml
from vlga.data.synth.world import DEBRIS_BRAKE_MPS2, DEBRIS_CATEGORY
from vlga.data.synth.writer import synth_config
from vlga.sim.criteria import BLOCKED, COLLISION_STATIC
from vlga.sim.drive import AgentSpec, run_route
from vlga.sim.expert import PrivilegedExpert
from vlga.sim.routes import make_route, route_scenes
from vlga.sim.world import SimWorld

OVERLAY = Path(__file__).parents[2] / "configs" / "positive_control.yaml"
WORLD = synth_config(read_yaml(OVERLAY)["data"]["synth"])


@pytest.fixture(scope="module")
def halt_route():
    """The first held-out route of seed 0 whose ego halts behind debris."""
    index = next(i for i in route_scenes(40, world=WORLD) if make_route(i, 0, 20, WORLD).scenario.ego.stop_s_m)
    return make_route(index, 0, 20, WORLD)


def test_the_expert_halts_behind_the_debris_and_ends_blocked_without_a_collision(halt_route):
    (debris,) = [a for a in halt_route.scenario.agents if a.category == DEBRIS_CATEGORY]
    # The scripted ego halts with the late emergency stop; the expert brakes early and gently on its own.
    assert halt_route.scenario.ego.brake_mps2 == DEBRIS_BRAKE_MPS2
    record, _, _ = run_route(0, halt_route, AgentSpec("privileged", PrivilegedExpert, ""))
    assert record["status"] == "Failed - Agent got blocked"
    assert not any(v for k, v in record["infractions"].items() if k not in ("min_speed_infractions", BLOCKED))
    # it stood behind the debris: the route runs on past it, as the scripted ego's cruise would
    assert 0 < record["scores"]["score_route"] < 100
    assert halt_route.s_m[-1] > debris.s0_m


def test_driving_on_into_the_debris_is_a_layout_collision_where_it_stands(halt_route):
    (debris,) = [a for a in halt_route.scenario.agents if a.category == DEBRIS_CATEGORY]
    params = SimWorld(halt_route).params
    record, _, _ = run_route(0, halt_route, scripted(lambda k: (0.0, 0.6, 0.0)), max_ticks=300)
    [message] = record["infractions"][COLLISION_STATIC]
    assert "type=static.prop.debris" in message
    x = float(message.split("(x=")[1].split(",")[0])
    # Straight roads run along +x: the rear axle stopped where the ego's front met the debris's rear.
    contact = debris.s0_m - debris.size_wlh[1] / 2 - params.centre_ahead_m - params.length_m / 2
    assert contact - 0.6 < x <= contact
    assert record["scores"]["score_penalty"] == pytest.approx(0.65)
    assert halt_route.scenario.ego.stop_s_m < x  # the scripted ego halted short of where this one crashed


def test_vlga_drive_world_drives_the_overlays_held_out_scenes(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["drive", "--agent", "constant-velocity", "--routes", "1", "--keyframes", "3", "--world",
                 str(OVERLAY), "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert data["vlga_route_set"]["scenes"] == [f"synth-{WORLD.num_scenes:04d}"]  # past the world's scenes
    assert f"({WORLD.num_scenes} scenes) holds them" in data["vlga_route_set"]["label"]
    kind = make_route(WORLD.num_scenes, 0, 3, WORLD).scenario.kind
    assert data["_checkpoint"]["records"][0]["scenario_name"] == f"{kind}_{WORLD.num_scenes}"
    assert np.isin(kind, WORLD.kinds)
    capsys.readouterr()
    bad = tmp_path / "bad.yaml"
    bad.write_text("data: {batch_size: 2}\n")
    assert main(["drive", "--agent", "privileged", "--routes", "1", "--world", str(bad), "--out",
                 str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--world {bad}: no data.synth" in err[0]
