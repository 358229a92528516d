"""VLGAAgent under Bench2Drive's harness: the ``+save_name`` config path and ``metric_info.json``."""

import json
import math
from datetime import datetime
from types import SimpleNamespace

import pytest
from test_agent import AHEAD, STRAIGHT, FakePlanner, _input, set_route

from vlga.closed_loop import VLGAAgent
from vlga.closed_loop.config import split_harness_path
from vlga.closed_loop.records import RouteRecord
from vlga.closed_loop.smoothness import comfortness


def harness_save_name(route_name="RouteScenario_1711_rep0", town="Town12", scenario="Accident_1",
                      weather_id=3, when=datetime(2026, 12, 16, 13, 5, 9)):
    """Bench2Drive 0.0.4 leaderboard_evaluator's save name: route, town, scenario, weather, %m_%d_%H_%M_%S."""
    return f"{route_name}_{town}_{scenario}_{weather_id}_{when.strftime('%m_%d_%H_%M_%S')}"


def _write_config(folder, **extra):
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["checkpoint: model.safetensors", "device: cpu", "image_size: [18, 32]", "dtype: float32",
             *(f"{k}: {v}" for k, v in extra.items())]
    path = folder / "agent.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _agent(monkeypatch, conf):
    monkeypatch.setattr("vlga.closed_loop.agent.load_planner",
                        lambda config, checkpoint, **_: FakePlanner(STRAIGHT))
    agent = VLGAAgent("localhost", 2000)
    set_route(agent, AHEAD)
    agent.setup(conf)
    return agent


def test_config_path_with_and_without_the_harness_suffix(tmp_path, monkeypatch):
    monkeypatch.delenv("IS_BENCH2DRIVE", raising=False)
    # A '+' in a folder name must not be taken for the harness's separator.
    conf = _write_config(tmp_path / "team+agents", controller="{aim_rule: nearest_waypoint}")
    first, second = harness_save_name(), harness_save_name("RouteScenario_2084_rep0", "Town05", "YieldToEV_1")
    # The evaluator appends '+<save_name>' to args.agent_config before every route, onto the last value.
    assert split_harness_path(str(conf)) == (str(conf), None)
    assert split_harness_path(f"{conf}+{first}") == (str(conf), first)
    assert split_harness_path(f"{conf}+{first}+{second}") == (str(conf), second)
    for path in (str(conf), f"{conf}+{first}", f"{conf}+{first}+{second}"):
        agent = _agent(monkeypatch, path)
        assert agent.cfg.controller.aim_rule == "nearest_waypoint"
        assert agent.save_name == {str(conf): None, f"{conf}+{first}": first}.get(path, second)


class FakeHero:
    """The getters of a ``carla.Actor`` that drives along CARLA +x with acceleration ``accel``."""

    def __init__(self):
        self.t, self.accel = 0.0, 1.0

    def get_acceleration(self):
        return SimpleNamespace(x=self.accel, y=0.0, z=0.0)

    def get_angular_velocity(self):
        return SimpleNamespace(x=0.0, y=0.0, z=0.0)

    def get_transform(self):
        vec = SimpleNamespace
        return SimpleNamespace(location=vec(x=0.5 * self.accel * self.t ** 2, y=0.0, z=0.0),
                               rotation=vec(roll=0.0, pitch=0.0, yaw=0.0),
                               get_forward_vector=lambda: vec(x=1.0, y=0.0, z=0.0),
                               get_right_vector=lambda: vec(x=0.0, y=1.0, z=0.0))


def _drive(agent, hero, accels):
    agent.hero_actor = hero
    for k, accel in enumerate(accels):
        hero.t, hero.accel = 0.05 * k, accel
        agent.run_step(_input(), 0.05 * k)
    agent.destroy()


@pytest.mark.parametrize("accels, comfort", [
    ([1.0] * 60, 1.0),  # gentle constant acceleration: every 20-step segment comfortable
    # Hard braking in the second segment only: lon. acceleration below -4.05 m/s^2 there.
    ([1.0] * 20 + [-6.0] * 20 + [1.0] * 20, 2 / 3),
])
def test_metric_info_is_what_the_official_tool_reads(tmp_path, monkeypatch, accels, comfort):
    monkeypatch.setenv("SAVE_PATH", str(tmp_path / "eval"))
    save_name = harness_save_name()
    agent = _agent(monkeypatch, f"{_write_config(tmp_path)}+{save_name}")
    _drive(agent, FakeHero(), accels)
    path = tmp_path / "eval" / save_name / "metric_info.json"
    data = json.loads(path.read_text())
    assert list(data) == [str(k) for k in range(len(accels))]  # one entry per agent step, in order
    assert set(data["0"]) == {"acceleration", "angular_velocity", "forward_vector", "right_vector",
                              "location", "rotation"}
    assert data["59"]["location"] == [pytest.approx(0.5 * accels[-1] * (0.05 * 59) ** 2), 0.0, 0.0]
    # The official script's arithmetic (vlga.closed_loop.smoothness, equal to it on its golden files),
    # fed the way it is: <metric_dir>/<record save_name>/metric_info.json.
    record = RouteRecord(route_id="RouteScenario_1711", scenario_type="Accident", status="Completed",
                         score_route=100.0, score_composed=100.0, infractions={}, save_name=save_name)
    assert comfortness([record], tmp_path / "eval") == pytest.approx(comfort)


def test_no_metric_info_without_a_directory_or_an_ego_actor(tmp_path, monkeypatch):
    monkeypatch.delenv("SAVE_PATH", raising=False)
    agent = _agent(monkeypatch, f"{_write_config(tmp_path)}+{harness_save_name()}")
    assert agent.metric_info is None
    monkeypatch.setenv("SAVE_PATH", str(tmp_path / "eval"))
    agent = _agent(monkeypatch, str(_write_config(tmp_path, metric_dir=str(tmp_path / "mine"))))
    agent.run_step(_input(), 0.0)  # no hero actor: nothing to log, and no crash
    agent.destroy()
    assert not (tmp_path / "mine").exists() and not (tmp_path / "eval").exists()
    assert math.isfinite(agent.last_output.steer)
