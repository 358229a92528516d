"""P and A (UniDriveVLA's) inside vlga's MoT: what they read from upstream, the action stream's mask, A's
targets and sampler, and one-line errors."""

from __future__ import annotations

import pytest
import torch
from toy import toy

from vlga.config import ConfigError, from_dict
from vlga.experts import build
from vlga.experts.action import X_T, ActionConfig, ActionExpert, T
from vlga.experts.perception import PerceptionConfig, PerceptionExpert
from vlga.mot import MoT


def action(**kw) -> ActionExpert:
    return ActionExpert(ActionConfig(sees=["x"], **kw)).eval()


def hidden(a, batch):
    torch.manual_seed(0)  # the same U stand-in each call
    mot = MoT({"x": toy("x"), "action": a})
    with torch.no_grad():
        streams = {"x": mot.experts["x"].embed(batch, {}), "action": a.embed(batch, {})}
        return mot(streams).hidden["action"]


def step_batch(a, x_t):
    g = torch.Generator().manual_seed(0)
    return {**a.example_batch(2, g), "x": torch.randn(2, 5, 8, generator=g), X_T: x_t, T: torch.full((2,), 0.5)}


def test_history_token_sees_only_itself_while_the_others_see_the_actions():
    a = action()
    x_t = torch.randn(2, 6, 2)
    base, moved = hidden(a, step_batch(a, x_t)), hidden(a, step_batch(a, x_t + 1.0))
    torch.testing.assert_close(moved[:, 0], base[:, 0])  # history | status + actions
    assert not torch.allclose(moved[:, 1], base[:, 1]) and not torch.allclose(moved[:, 2:], base[:, 2:])


def test_without_history_the_stream_is_status_then_actions_bidirectional():
    a = action(history_token=False, num_commands=6, command_key="command_b2d")
    batch = step_batch(a, torch.randn(2, 6, 2))
    stream = a.embed(batch, {})
    assert stream.tokens.shape[1] == 1 + 6 and bool((stream.segment == 1).all())
    assert a.tokens.status_mlp.fc1.in_features == 6 + 6


def test_status_comes_from_the_batch_or_from_perception():
    a = action()
    batch = step_batch(a, torch.randn(2, 6, 2))
    predicted = torch.randn(2, 6)
    gt = a.status(batch, {"perception": {"ego_status": predicted}})
    a.ego_status_source = "predicted"
    pred = a.status(batch, {"perception": {"ego_status": predicted}})
    torch.testing.assert_close(pred[:, 3:], predicted)
    torch.testing.assert_close(gt[:, :3], pred[:, :3])  # the command is an input in both protocols
    assert not torch.allclose(gt[:, 3:], pred[:, 3:])
    with pytest.raises(KeyError, match=r"upstream\['perception'\]\['ego_status'\]"):
        a.status(batch, {})


def test_nine_status_dims_give_the_status_token_the_ego_velocity():
    a = action(status_dims=9)
    batch = step_batch(a, torch.randn(2, 6, 2))
    assert a.tokens.status_mlp.fc1.in_features == 3 + 9
    status = a.status(batch, {})
    # LIDAR_TOP (x right, y forward) velocity -> UniDriveVLA's ego frame (x forward, y left), after the 6 entries.
    torch.testing.assert_close(status[:, 3 + 6:3 + 8], torch.stack([batch["ego_velocity"][:, 1],
                                                                  -batch["ego_velocity"][:, 0]], dim=-1))
    faster = {**batch, "ego_velocity": batch["ego_velocity"] * 1.5}
    assert not torch.allclose(hidden(a, faster), hidden(a, batch))
    a.ego_status_source = "predicted"
    with pytest.raises(ValueError, match="status_dims is 9 but perception's ego_status read-out has 6"):
        a.status(batch, {"perception": {"ego_status": torch.randn(2, 6)}})
    with pytest.raises(ValueError, match="action.status_dims is 10"):
        action(status_dims=10)


def test_perception_names_the_upstream_features_it_needs():
    p = PerceptionExpert(PerceptionConfig())
    g = torch.Generator().manual_seed(0)
    batch, upstream = p.example_batch(2, g), p.example_upstream(2, g)
    with pytest.raises(KeyError, match=r"upstream\['understanding'\]\['vision_levels'\]"):
        p.embed(batch, {})
    levels = upstream["understanding"]["vision_levels"]
    with pytest.raises(ValueError, match="shares 3 vision levels"):
        p.embed(batch, {"understanding": {**upstream["understanding"], "vision_levels": levels[:, :, :1].repeat(
            1, 1, 3, 1, 1)}})


def test_perception_tokens_follow_the_vision_features_and_losses_train_the_front_end():
    p = PerceptionExpert(PerceptionConfig())
    g = torch.Generator().manual_seed(0)
    batch, upstream = p.example_batch(2, g), p.example_upstream(2, g)
    stream = p.embed(batch, upstream)
    c = p.config.front_end
    assert stream.tokens.shape == (2, 2 * c.num_det + c.num_map + c.num_occ + 1, p.config.hidden_size)
    shifted = {"understanding": {**upstream["understanding"],
                                 "vision_levels": upstream["understanding"]["vision_levels"] + 1.0}}
    assert not torch.allclose(p.embed(batch, shifted).tokens, stream.tokens)
    out = p.read(stream.tokens, stream, batch)
    assert out["ego_status"].shape == (2, 6) and out["agent_boxes"].shape == (2, c.num_det, 9)
    losses = p.loss(out, stream, batch)
    assert set(losses) == set(p.loss_names) and all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    assert p.front_end.fusion.feature_proj[0].weight.grad.abs().sum() > 0


def test_the_bench2drive_status_layout_feeds_speed_rates_and_steer_to_the_status_token():
    nus, b2d = action(), action(status_layout="bench2drive")
    batch = step_batch(b2d, torch.randn(2, 6, 2))
    steered = {**batch, "ego_last_steer": batch["ego_last_steer"] + 0.5}
    assert not torch.allclose(b2d.status(steered, {}), b2d.status(batch, {}))
    torch.testing.assert_close(nus.status(steered, {}), nus.status(batch, {}))
    # speed, a_forward, a_left, rate about forward (LIDAR +y), about right (LIDAR +x), steer
    v, acc, w = batch["ego_velocity"], batch["ego_accel"], batch["ego_angular_velocity"]
    expected = torch.stack([v[:, 1], acc[:, 1], -acc[:, 0], w[:, 1], w[:, 0], batch["ego_last_steer"]], -1)
    torch.testing.assert_close(b2d.status(batch, {})[:, 3:], expected)
    with pytest.raises(KeyError, match=r"status_layout 'bench2drive'\) needs batch\['ego_last_steer'\]"):
        b2d.status({k: val for k, val in batch.items() if k != "ego_last_steer"}, {})


@pytest.mark.parametrize("expert", ["action", "perception"])
def test_an_unknown_status_layout_names_the_key(expert):
    with pytest.raises(ValueError, match=rf"{expert}\.status_layout: 'carla' is not one of nuscenes, bench2"):
        if expert == "action":
            action(status_layout="carla")
        else:
            PerceptionExpert(PerceptionConfig(status_layout="carla"))


def _perception_status_loss(layout):
    """P's ego-status loss on its example batch, the two stages' predictions, the target."""
    p = PerceptionExpert(PerceptionConfig(status_layout=layout))
    g = torch.Generator().manual_seed(0)
    batch, upstream = p.example_batch(2, g), p.example_upstream(2, g)
    stream = p.embed(batch, upstream)
    out = p.read(stream.tokens, stream, batch)
    stage1 = p._predictions(stream.extras["front_end"].stage1.predictions[-1])["ego_status"]
    return p, batch, stream, out, stage1


def test_nuscenes_status_loss_is_the_plain_l1_on_the_can_bus_layout():
    p, batch, stream, out, stage1 = _perception_status_loss("nuscenes")
    a, yaw = batch["ego_accel"], batch["ego_yaw_rate"]
    target = torch.stack([a[:, 1], -a[:, 0], torch.full_like(yaw, 9.80665), 0 * yaw, 0 * yaw, yaw], -1)
    expected = sum(torch.nn.functional.l1_loss(s.float(), target) for s in (stage1, out["ego_status"]))
    torch.testing.assert_close(p.loss(out, stream, batch)["ego_status"], expected)


def test_bench2drive_status_loss_ignores_abnormal_speed_and_acceleration():
    p, batch, stream, out, stage1 = _perception_status_loss("bench2drive")
    batch["ego_velocity"][0, 1] = 25.0  # sample 0: speed above 20 m/s
    batch["ego_accel"][1] = torch.tensor([30.0, 30.0])  # sample 1: 42 m/s² in the plane
    loss = p.loss(out, stream, batch)["ego_status"]
    mask = torch.ones(2, 6)
    mask[0, 0], mask[1, 1:3] = 0.0, 0.0
    target = torch.stack([batch["ego_velocity"][:, 1], batch["ego_accel"][:, 1], -batch["ego_accel"][:, 0],
                          batch["ego_angular_velocity"][:, 1], batch["ego_angular_velocity"][:, 0],
                          batch["ego_last_steer"]], -1)
    # mmdet's L1Loss with a weight: the weighted sum over the mean of all B x 6 entries
    expected = sum(((s.float() - target).abs() * mask).sum() / 12 for s in (stage1, out["ego_status"]))
    torch.testing.assert_close(loss, expected)
    masked = out["ego_status"].clone()
    masked[0, 0] += 3.0
    masked[1, 1:3] -= 3.0
    torch.testing.assert_close(p.loss({**out, "ego_status": masked}, stream, batch)["ego_status"], loss)
    kept = out["ego_status"].clone()
    kept[1, 0] += 3.0
    assert not torch.allclose(p.loss({**out, "ego_status": kept}, stream, batch)["ego_status"], loss)


def test_training_embed_normalises_the_deltas_and_noises_them_along_the_interpolant():
    a = action()
    batch = a.example_batch(2, torch.Generator().manual_seed(0))
    batch["x"] = torch.randn(2, 5, 8)
    extras = a.embed(batch, {}).extras
    fut = batch["ego_fut_traj"]
    deltas = torch.cat([fut[:, :1], fut[:, 1:] - fut[:, :-1]], dim=1)
    # UniDriveVLA's nuScenes statistics, σ + 1e-6 as it (de)normalises
    expected = (deltas - torch.tensor([0.0233, 2.2707])) / (torch.tensor([0.3427, 1.8668]) + 1e-6)
    torch.testing.assert_close(extras["actions"], expected)
    t = extras["t"][:, None, None]
    torch.testing.assert_close(extras["x_t"], t * extras["noise"] + (1 - t) * expected)
    assert bool(((extras["t"] >= 0.001) & (extras["t"] <= 1.0)).all())


def test_generate_integrates_from_the_noise_and_denormalises_to_waypoints():
    a = action(num_sample_steps=10, delta_mean=[0.0, 2.0], delta_std=[0.5, 1.0])
    noise, c, times = torch.randn(2, 6, 2), torch.randn(2, 6, 2), []

    def step(overrides):
        times.append(overrides[T][0].item())
        return {"velocity": c}

    out = a.generate(step, {"action_noise": noise, "command": torch.zeros(2, dtype=torch.long)}, {})
    # A constant field: ten Euler steps of -0.1 c from t = 1 land on noise - c, then σ, μ and the running sum.
    expected = torch.cumsum((noise - c) * (torch.tensor([0.5, 1.0]) + 1e-6) + torch.tensor([0.0, 2.0]), dim=1)
    torch.testing.assert_close(out["trajectory"], expected)
    assert times == pytest.approx([1.0 - 0.1 * i for i in range(10)])


def test_missing_inputs_and_an_unknown_status_source_are_one_line():
    a = action()
    batch = step_batch(a, torch.randn(2, 6, 2))
    with pytest.raises(KeyError, match=r"action: the history token \(the policy's processor adds it\) needs "
                                       r"batch\['hist_traj'\]"):
        a.embed({k: v for k, v in batch.items() if k != "hist_traj"}, {})
    training = {k: v for k, v in batch.items() if k not in (X_T, T, "ego_fut_traj")}
    with pytest.raises(KeyError, match=r"training \(a batch without action_x_t\) needs batch\['ego_fut_traj'\]"):
        a.embed(training, {})
    a.ego_status_source = "both"
    with pytest.raises(ValueError, match="ego_status_source 'both' is not one of gt, predicted"):
        a.status(batch, {})


@pytest.mark.parametrize(("key", "replacement"), [
    ("num_agent_queries", "P's agents are the sparse front end's anchors, use front_end.num_det"),
    ("num_map_points", "use front_end.map_points"),
])
def test_a_key_of_the_removed_learned_query_perception_names_its_replacement(key, replacement):
    with pytest.raises(ConfigError) as err:
        build("perception", "perception", {key: 16})
    assert str(err.value) == f"model.policy.experts.perception.config: key '{key}' was removed; {replacement}"


@pytest.mark.parametrize("config", [PerceptionConfig, ActionConfig])
def test_removed_checkpoint_keys_fail_in_one_line_naming_the_key(config):
    with pytest.raises(ConfigError, match=r"^model\.experts\.x\.config: unknown key 'freeze_checkpoint'"):
        from_dict(config, {"freeze_checkpoint": True}, "model.experts.x.config")
