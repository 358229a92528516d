"""Every registered expert, built-in or plugin, honours the Expert contract (timm-style parametrised test)."""

import dataclasses

import pytest
import torch

from toy import toy
from vlga import experts
from vlga.experts import Expert, ExpertConfig
from vlga.mot import MoT, MoTConfig

NAMES = sorted({e.name for e in experts.available()})


def mot_config(expert):
    """The shared RoPE must agree with an expert that carries its own (a pretrained VLM)."""
    return MoTConfig(rope_theta=getattr(expert.config, "rope_theta", 1e4),
                     mrope_section=getattr(expert.config, "mrope_section", None))


def build_alone(name):
    cls = experts.get(name)
    cfg = cls.Config()
    cfg.sees = []
    return cls(cfg)


@pytest.mark.parametrize("name", NAMES)
def test_declares_the_interface(name):
    cls = experts.get(name)
    assert issubclass(cls, Expert)
    assert dataclasses.is_dataclass(cls.Config) and issubclass(cls.Config, ExpertConfig)
    assert cls.position_rule in ("own", "continue")
    expert = build_alone(name)
    modules = dict(expert.named_modules())
    for part in expert.frozen_parts + expert.training_only_parts:
        assert part in modules, f"{name} declares part '{part}' it does not have"
    assert isinstance(expert.loss_names, tuple)


@pytest.mark.parametrize("name", NAMES)
def test_forwards_alone_and_is_unaffected_by_a_later_expert(name):
    expert = build_alone(name)
    cfg = expert.config
    observer = toy("zz_observer", sees=[name], hidden=16, layers=cfg.num_layers, num_heads=cfg.num_heads,
                   num_kv_heads=cfg.num_kv_heads, head_dim=cfg.head_dim)
    mot = MoT({name: expert, "observer": observer}, mot_config(expert))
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


@pytest.mark.parametrize("name", NAMES)
def test_gradient_checkpointing_changes_nothing(name):
    expert = build_alone(name)
    mot = MoT({name: expert}, mot_config(expert))
    g = torch.Generator().manual_seed(1)
    batch = expert.example_batch(2, g)
    upstream = expert.example_upstream(2, g)
    expert.eval()
    with torch.no_grad():
        stream = expert.embed(batch, upstream)
    trainable = [p for n, p in expert.named_parameters() if n.startswith("layers.")]
    plain = mot({name: stream}).hidden[name][stream.valid].square().mean()
    grads = torch.autograd.grad(plain, trainable, allow_unused=True)
    expert.config.gradient_checkpointing = True
    ckpt = mot({name: stream}).hidden[name][stream.valid].square().mean()
    grads2 = torch.autograd.grad(ckpt, trainable, allow_unused=True)
    torch.testing.assert_close(ckpt, plain)
    for a, b in zip(grads, grads2):
        if a is not None:
            torch.testing.assert_close(a, b)
