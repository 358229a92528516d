import pytest
import torch
from toy import toy

from vlga.experts.action import ActionConfig, ActionExpert
from vlga.experts.geometry import GeometryConfig, GeometryExpert
from vlga.experts.perception import PerceptionConfig, PerceptionExpert
from vlga.mot import MoT


def action(**kw) -> ActionExpert:
    return ActionExpert(ActionConfig(**kw))


def batch_for(expert, b=2):
    return expert.example_batch(b, torch.Generator().manual_seed(0))


def test_training_embed_normalises_deltas_and_the_loss_is_masked_mse_to_eps_minus_a():
    a = action(sees=[])
    a.set_action_stats(torch.tensor([0.1, 2.0]), torch.tensor([0.5, 1.5]))
    batch = batch_for(a)
    stream = a.embed(batch, {})
    fut = batch["ego_fut_traj"]
    deltas = torch.cat([fut[:, :1], fut[:, 1:] - fut[:, :-1]], dim=1)
    expected_a = (deltas - torch.tensor([0.1, 2.0])) / torch.tensor([0.5, 1.5])
    assert torch.allclose(stream.extras["actions"], expected_a, atol=1e-6)
    t = stream.extras["t"]
    assert ((t >= 0.001) & (t <= 1.0)).all()
    velocity = torch.randn(2, 6, 2)
    u = stream.extras["noise"] - expected_a
    expected = ((velocity - u)[:, :5] ** 2).mean()  # the example masks the last step
    assert a.loss({"velocity": velocity}, stream, batch)["flow"].item() == pytest.approx(
        expected.item(), rel=1e-5
    )


def test_training_tokens_embed_the_interpolant():
    a = action(sees=[])
    batch = batch_for(a)
    stream = a.embed(batch, {})
    ex = stream.extras
    x_t = ex["t"][:, None, None] * ex["noise"] + (1 - ex["t"][:, None, None]) * ex["actions"]
    again = a.embed(batch | {"action_x_t": x_t, "action_t": ex["t"]}, {})
    assert torch.allclose(again.tokens, stream.tokens, atol=1e-5)


def test_action_stats_are_persistent_and_validated():
    a = action(sees=[])
    a.set_action_stats([0.0, 2.0], [1.0, 2.0])
    assert torch.equal(a.state_dict()["delta_std"], torch.tensor([1.0, 2.0]))
    with pytest.raises(ValueError, match="std > 0"):
        a.set_action_stats([0.0, 0.0], [1.0, 0.0])


def test_ego_status_switch_changes_only_the_conditioning_source():
    a = action(sees=[])
    batch = batch_for(a) | {"action_x_t": torch.randn(2, 6, 2), "action_t": torch.tensor([0.3, 0.8])}
    weights = {k: v.clone() for k, v in a.state_dict().items()}
    gt_tokens = a.embed(batch, {}).tokens
    same = {
        "perception": {
            "ego_velocity": batch["ego_velocity"],
            "ego_accel": batch["ego_accel"],
            "ego_command_logits": torch.nn.functional.one_hot(batch["command"], 3).float(),
        }
    }
    a.ego_status_source = "predicted"
    assert torch.equal(a.embed(batch, same).tokens, gt_tokens)
    other = {"perception": dict(same["perception"], ego_velocity=batch["ego_velocity"] + 1.0)}
    diff = a.embed(batch, other).tokens - gt_tokens

    def ego(v):
        return a.conditioning.ego(
            torch.cat([v, batch["ego_accel"], same["perception"]["ego_command_logits"]], -1)
        )

    expected = ego(batch["ego_velocity"] + 1.0) - ego(batch["ego_velocity"])
    assert torch.allclose(diff, expected[:, None].expand_as(diff), atol=1e-5)
    assert all(torch.equal(v, weights[k]) for k, v in a.state_dict().items())
    a.ego_status_source = "gt"
    assert torch.equal(a.embed(batch, other).tokens, gt_tokens)  # the GT path ignores perception
    a.ego_status_source = "both"
    with pytest.raises(ValueError, match="ego_status_source"):
        a.embed(batch, {})
    a.ego_status_source = "predicted"
    with pytest.raises(KeyError, match="ego_velocity"):
        a.embed(batch, {})


def test_generate_integrates_and_denormalises_to_waypoints():
    a = action(sees=[], num_sample_steps=10)
    a.set_action_stats(torch.tensor([0.0, 2.0]), torch.tensor([0.5, 1.0]))
    noise = torch.randn(2, 6, 2)
    c = torch.randn(2, 6, 2)
    times = []

    def step(overrides):
        times.append(overrides["action_t"][0].item())
        return {"velocity": c}

    out = a.generate(step, {"action_noise": noise}, {})
    expected = torch.cumsum((noise - c) * torch.tensor([0.5, 1.0]) + torch.tensor([0.0, 2.0]), dim=1)
    assert torch.allclose(out["trajectory"], expected, atol=1e-5)
    assert times == pytest.approx([1.0 - 0.1 * i for i in range(10)])


def four_experts():
    u = toy("x", hidden=64, ffn=128)
    return MoT(
        {
            "understanding": u,
            "perception": PerceptionExpert(PerceptionConfig()),
            "geometry": GeometryExpert(GeometryConfig()),
            "action": ActionExpert(ActionConfig()),
        }
    )


def test_four_expert_training_step_and_cached_prefix_sampling():
    mot = four_experts()
    gen = torch.Generator().manual_seed(0)
    batch = {"x": torch.randn(2, 5, 8)}
    for name in ("perception", "geometry", "action"):
        batch |= mot.experts[name].example_batch(2, gen)
    streams = {n: mot.experts[n].embed(batch, {}) for n in mot.names}
    out = mot(streams)
    act = mot.experts["action"]
    flow = act.loss(act.read(out.hidden["action"], streams["action"], batch), streams["action"], batch)[
        "flow"
    ]
    flow.backward()
    assert act.in_proj.weight.grad is not None and act.conditioning.time[0].weight.grad is not None

    mot.eval()
    with torch.no_grad():
        prefix_names = ["understanding", "perception", "geometry"]
        pre = mot({n: streams[n] for n in prefix_names}, keep_kv=True)
        upstream = {
            "perception": mot.experts["perception"].read(
                pre.hidden["perception"], streams["perception"], batch
            )
        }
        batch["action_noise"] = torch.randn(2, 6, 2)

        def cached_step(overrides):
            s = act.embed(batch | dict(overrides), upstream)
            return act.read(mot({"action": s}, pre.prefix).hidden["action"], s, batch)

        def full_step(overrides):
            s = {
                **{n: streams[n] for n in prefix_names},
                "action": act.embed(batch | dict(overrides), upstream),
            }
            return act.read(mot(s).hidden["action"], s["action"], batch)

        cached = act.generate(cached_step, batch, upstream)["trajectory"]
        full = act.generate(full_step, batch, upstream)["trajectory"]
    assert cached.shape == (2, 6, 2)
    assert torch.allclose(cached, full, atol=1e-4)


def test_missing_inputs_name_the_key():
    a = action(sees=[])
    batch = batch_for(a)
    del batch["ego_past_traj"]
    with pytest.raises(KeyError, match=r"batch\['ego_past_traj'\]"):
        a.embed(batch, {})
