"""The registry resolves through real entry-point metadata: a pip-installed plugin, conflicts, failures."""

from pathlib import Path

import pytest

from vlga import experts
from vlga.experts import ExpertRegistryError


def test_builtins_are_discovered_from_metadata_without_import():
    names = {e.name: e for e in experts.available()}
    for builtin in ("understanding", "perception", "geometry", "action"):
        assert names[builtin].origin == "vlga"
    assert names["action"].target == "vlga.experts.action:ActionExpert"
    assert names["perception"].target == "vlga.experts.perception:PerceptionExpert"
    # One expert of each kind: the names UniDriveVLA's P and A had before are not registered beside them.
    assert not {"unidrivevla_perception", "unidrivevla_action"} & set(names)


def test_unknown_name_lists_available_and_how_to_register():
    with pytest.raises(ExpertRegistryError) as err:
        experts.get("lidar_expert")
    msg = str(err.value)
    assert "unknown expert 'lidar_expert'" in msg and "action" in msg and "vlga.experts" in msg
    assert "\n" not in msg


@pytest.mark.parametrize(("old", "new", "kind"), [("unidrivevla_perception", "perception", "P"),
                                                  ("unidrivevla_action", "action", "A")])
def test_a_renamed_expert_names_its_replacement_in_one_line(old, new, kind):
    with pytest.raises(ExpertRegistryError) as err:
        experts.get(old)
    msg = str(err.value)
    assert msg.startswith(f"expert '{old}' was renamed '{new}' (the paper's {kind}; ") and "\n" not in msg
    assert experts.get(new).__name__ == ("PerceptionExpert" if kind == "P" else "ActionExpert")


def test_pip_installed_plugin_registers_and_builds(with_plugin):
    entry = {e.name: e for e in experts.available()}["route_memory"]
    assert entry.origin == "vlga-plugin-demo"
    cls = experts.get("route_memory")
    expert = experts.build("memory", "route_memory", {"hidden_size": 32, "num_queries": 3})
    assert isinstance(expert, cls) and expert.queries.shape == (3, 32)


def test_bad_config_key_is_named():
    from vlga.config import ConfigError

    with pytest.raises(ConfigError, match=r"model.policy.experts.act.config: unknown key 'hiden_size'"):
        experts.build("act", "action", {"hiden_size": 3})


def test_yaml_config_uses_the_installed_plugin(with_plugin, tmp_path):
    import torch
    import yaml

    from vlga.policy import VLGAPolicy, load_policy_config

    tiny = yaml.safe_load((Path(__file__).parents[2] / "configs/model/tiny.yaml").read_text())
    heads = {k: tiny["experts"]["action"]["config"][k] for k in ("num_layers", "num_heads", "num_kv_heads", "head_dim")}
    tiny["experts"] = {
        "understanding": tiny["experts"]["understanding"],
        "memory": {"type": "route_memory", "config": {"hidden_size": 24, "intermediate_size": 48, "num_queries": 3,
                                                      "sees": ["understanding"], **heads}},
        "action": {"type": "action", "config": {**tiny["experts"]["action"]["config"],
                                                "sees": ["understanding", "memory"]}},
    }
    path = tmp_path / "with_plugin.yaml"
    path.write_text(yaml.safe_dump(tiny, sort_keys=False))
    policy = VLGAPolicy(load_policy_config(str(path))).eval()
    assert type(policy.experts["memory"]).__name__ == "RouteMemoryExpert"
    g = torch.Generator().manual_seed(0)
    batch = {**policy.experts["understanding"].example_batch(2, g), **policy.experts["action"].example_batch(2, g)}
    loss, parts = policy.losses(batch, {"action.flow": 1.0})
    assert torch.isfinite(loss) and set(parts) == {"action.flow"}
    traj = policy.plan(batch)["trajectory"]
    assert traj.shape == (2, 6, 2) and torch.isfinite(traj).all()
    # The action expert really reads the plugin's tokens: perturbing its queries changes the plan.
    noise = torch.randn(2, 6, 2, generator=g)
    before = policy.plan({**batch, "action_noise": noise})["trajectory"]
    with torch.no_grad():
        policy.experts["memory"].queries.add_(1.0)
    after = policy.plan({**batch, "action_noise": noise})["trajectory"]
    assert not torch.allclose(before, after)
