"""Every registered expert, built-in or plugin, honours the Expert contract (timm-style parametrised test):
its interface, forward alone, masks, gradient checkpointing, a gradient for every trainable parameter,
loss keys, generate(), a state-dict round trip and example_batch."""

import dataclasses

import pytest
import torch
from plugin_fixture import activate, registered
from safetensors.torch import save_file
from toy import toy

from vlga import experts, weights
from vlga.experts import Expert, ExpertConfig
from vlga.mot import MoT, MoTConfig

NAMES = registered("vlga.experts", experts.available())


@pytest.fixture(params=NAMES)
def name(request):
    """A registered expert's name, plug-ins included."""
    return activate(request, "vlga.experts")


def build_alone(name, seed=0):
    torch.manual_seed(seed)
    cls = experts.get(name)
    cfg = cls.Config()
    cfg.sees = []
    return cls(cfg)


def run_alone(expert, batch, upstream, seed=7):
    """embed -> MoT of this expert alone -> read; the expert's own randomness (flow time, noise) seeded."""
    torch.manual_seed(seed)
    stream = expert.embed(batch, upstream)
    hidden = MoT({"x": expert}).forward({"x": stream}).hidden["x"]
    return stream, expert.read(hidden, stream, batch)


def test_declares_the_interface(name):
    cls = experts.get(name)
    assert issubclass(cls, Expert)
    assert dataclasses.is_dataclass(cls.Config) and issubclass(cls.Config, ExpertConfig)
    assert cls.position_rule in ("own", "continue")
    expert = build_alone(name)
    modules = dict(expert.named_modules())
    for part in expert.frozen_parts + expert.training_only_parts + tuple(expert.external_weights()):
        assert part in modules, f"{name} declares part '{part}' it does not have"
    assert isinstance(expert.loss_names, tuple)


def test_forwards_alone_and_is_unaffected_by_a_later_expert(name):
    expert = build_alone(name)
    cfg = expert.config
    observer = toy("zz_observer", sees=[name], hidden=16, layers=cfg.num_layers, num_heads=cfg.num_heads,
                   num_kv_heads=cfg.num_kv_heads, head_dim=cfg.head_dim)
    mot = MoT({name: expert, "observer": observer}, MoTConfig())
    g = torch.Generator().manual_seed(0)
    batch = expert.example_batch(2, g)
    upstream = expert.example_upstream(2, g)
    batch["zz_observer"] = torch.randn(2, 3, 8, generator=g)
    expert.eval()
    with torch.no_grad():
        stream = expert.embed(batch, upstream)
        b, n, d = stream.tokens.shape
        assert (b, d) == (2, cfg.hidden_size) and stream.valid.shape == (b, n)
        out = mot({name: stream, "observer": observer.embed(batch, {})}).hidden
        assert torch.isfinite(out[name][stream.valid]).all()
        read = expert.read(out[name], stream, batch)
        assert isinstance(read, dict) and all(torch.is_tensor(v) for v in read.values())
        batch2 = dict(batch, zz_observer=batch["zz_observer"] + 1.0)
        out2 = mot({name: stream, "observer": observer.embed(batch2, {})}).hidden
    torch.testing.assert_close(out2[name], out[name])
    assert not torch.allclose(out2["observer"], out["observer"])


def test_gradient_checkpointing_recomputes_the_layers_and_changes_nothing(name):
    expert = build_alone(name)
    mot = MoT({name: expert}, MoTConfig())
    g = torch.Generator().manual_seed(1)
    batch = expert.example_batch(2, g)
    upstream = expert.example_upstream(2, g)
    expert.eval()
    with torch.no_grad():
        stream = expert.embed(batch, upstream)
    trainable = [p for n, p in expert.named_parameters() if n.startswith("layers.")]
    # Calls of the layers' leaf modules, split into those of the forward and those of the backward.
    calls = {"forward": 0, "backward": 0}
    phase = ["forward"]
    leaves = [m for m in expert.layers.modules() if not list(m.children())]
    hooks = [m.register_forward_pre_hook(lambda *_: calls.__setitem__(phase[0], calls[phase[0]] + 1))
             for m in leaves]

    def loss_and_grads():
        calls.update(forward=0, backward=0)
        phase[0] = "forward"
        loss = mot({name: stream}).hidden[name][stream.valid].square().mean()
        phase[0] = "backward"
        return loss, torch.autograd.grad(loss, trainable, allow_unused=True), dict(calls)

    plain, grads, plain_calls = loss_and_grads()
    expert.config.gradient_checkpointing = True
    ckpt, grads2, ckpt_calls = loss_and_grads()
    for h in hooks:
        h.remove()
    assert plain_calls == {"forward": ckpt_calls["forward"], "backward": 0} and plain_calls["forward"] > 0
    # Non-reentrant checkpointing reruns every checkpointed call once while back-propagating.
    assert ckpt_calls["backward"] == ckpt_calls["forward"], ckpt_calls
    torch.testing.assert_close(ckpt, plain)
    for a, b in zip(grads, grads2):
        if a is not None:
            torch.testing.assert_close(a, b)


def test_losses_are_declared_finite_scalars_and_every_trainable_parameter_gets_a_gradient(name):
    expert = build_alone(name).train()
    g = torch.Generator().manual_seed(2)
    batch, upstream = expert.example_batch(2, g), expert.example_upstream(2, g)
    stream, outputs = run_alone(expert, batch, upstream)
    losses = expert.loss(outputs, stream, batch)
    assert set(losses) <= set(expert.loss_names), f"{name}: undeclared losses {set(losses) - set(expert.loss_names)}"
    for key, value in losses.items():
        assert value.ndim == 0 and torch.isfinite(value), f"{name}.{key} = {value}"
    # Losses plus every read-out: a parameter that neither reaches stalls DDP once it is trainable.
    objective = sum(losses.values()) + sum(v.float().mean() for v in outputs.values() if v.is_floating_point())
    objective.backward()
    starved = [n for n, p in expert.named_parameters() if p.requires_grad and p.grad is None]
    assert not starved, f"{name}: trainable parameters without a gradient: {starved[:5]} ({len(starved)} in all)"


#: The registered experts that plan iteratively (override Expert.generate); the others decode in one pass.
PLANNERS = sorted(e.name for e in experts.available() if experts.get(e.name).generate is not Expert.generate)


@pytest.mark.parametrize("planner", PLANNERS)
def test_generate_integrates_the_steps_it_runs_from_its_draw(planner):
    expert = build_alone(planner).eval()
    g = torch.Generator().manual_seed(3)
    batch, upstream = expert.example_batch(2, g), expert.example_upstream(2, g)
    mot = MoT({planner: expert}, MoTConfig())

    def generate(seed: int, field_scale: float):
        """generate() from torch seed ``seed``, its steps' outputs scaled by ``field_scale`` -> (result, steps)."""
        steps = []

        def step(overrides):
            steps.append(sorted(overrides))
            merged = {**batch, **overrides}
            stream = expert.embed(merged, upstream)
            out = expert.read(mot({planner: stream}).hidden[planner], stream, merged)
            return {k: field_scale * v for k, v in out.items()}

        torch.manual_seed(seed)
        with torch.no_grad():
            return expert.generate(step, batch, upstream), steps

    plan, steps = generate(0, 1.0)
    assert steps and plan and all(torch.is_tensor(v) and torch.isfinite(v).all() and v.shape[0] == 2
                                  for v in plan.values())
    if hasattr(expert.config, "num_sample_steps"):
        assert len(steps) == expert.config.num_sample_steps
    again, _ = generate(0, 1.0)
    other_draw, _ = generate(1, 1.0)
    no_field, _ = generate(0, 0.0)
    for key, value in plan.items():
        assert torch.equal(again[key], value), f"{planner}: the same draw planned {key} differently"
        assert not torch.allclose(other_draw[key], value), f"{planner}: {key} does not depend on the draw"
        assert not torch.allclose(no_field[key], value), f"{planner}: {key} does not depend on the steps"


def test_state_dict_round_trips_through_the_strict_loader(name, tmp_path):
    source, fresh = build_alone(name, seed=0).eval(), build_alone(name, seed=1).eval()
    path = tmp_path / f"{name}.safetensors"
    save_file({k: v.contiguous() for k, v in source.state_dict().items()}, str(path))
    weights.load(fresh, weights.read_file(path), str(path))
    g = torch.Generator().manual_seed(4)
    batch, upstream = source.example_batch(2, g), source.example_upstream(2, g)
    with torch.no_grad():
        expected, got = run_alone(source, batch, upstream)[1], run_alone(fresh, batch, upstream)[1]
    assert expected.keys() == got.keys()
    for key in expected:
        torch.testing.assert_close(got[key], expected[key], rtol=0, atol=0, msg=f"{name}: {key}")


def test_example_batch_is_batch_first_and_seeded(name):
    expert = build_alone(name)
    one = expert.example_batch(3, torch.Generator().manual_seed(5))
    two = expert.example_batch(3, torch.Generator().manual_seed(5))
    assert one and all(v.shape[0] == 3 for v in one.values() if torch.is_tensor(v))
    assert one.keys() == two.keys() and all(torch.equal(one[k], two[k]) for k in one)
