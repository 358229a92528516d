"""The agent reports where its ticks' time went (the plan's parts and the controller) and passes its compile
key to the planner."""

from pathlib import Path

import pytest
import torch
from test_agent import AHEAD, STRAIGHT, FakePlanner, _input, agent_with

from vlga.closed_loop.planner import CheckpointPlanner
from vlga.policy import VLGAPolicy, load_policy_config

pytestmark = pytest.mark.usefixtures("without_carla")

TINY = Path(__file__).parents[2] / "configs/model/tiny.yaml"


def _agent(tmp_path, monkeypatch, make_planner, **cfg):
    built = []

    def load(config, checkpoint, compile=False, **_):
        built.append(compile)
        return make_planner(compile)

    agent = agent_with(tmp_path, monkeypatch, load, AHEAD, dtype="float32", image_size="[96, 192]", **cfg)
    return agent, built


def test_agent_logs_the_plan_split_per_route(tmp_path, monkeypatch, capsys):
    torch.manual_seed(0)
    policy = VLGAPolicy(load_policy_config(TINY))
    agent, built = _agent(tmp_path, monkeypatch, lambda compile: CheckpointPlanner(policy, compile))
    for tick in range(2):
        agent.run_step(_input(), 0.05 * tick)
    split = agent.time_split()
    assert built == [False] and set(split) == {"encode", "mask", "steps", "per step", "controller"}
    assert all(v > 0 for v in split.values())
    assert split["per step"] == pytest.approx(split["steps"] / 10)
    agent.destroy()
    assert "ms per tick over 2 ticks: encode " in capsys.readouterr().err


def test_compile_key_reaches_the_planner(tmp_path, monkeypatch):
    _, built = _agent(tmp_path, monkeypatch, lambda compile: FakePlanner(STRAIGHT), compile="true")
    assert built == [True]
