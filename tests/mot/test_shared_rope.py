"""The MoT applies one RoPE to every stream, taken from the expert whose weights expect it (U's M-RoPE), so a
model YAML never writes it twice; a disagreeing setting is refused naming the expert."""

import pytest
import torch

from toy import ToyExpert, toy
from vlga.mot import MoT, MoTConfig, RotarySpec


class OwnRope(ToyExpert):
    spec = RotarySpec(1e4, (4, 2, 2))

    @property
    def rope(self):
        return self.spec


def owner(key, spec=None, **kw):
    e = toy(key, **kw)
    e.__class__ = OwnRope
    if spec is not None:
        e.spec = spec
    return e


def inv_freq(theta, head_dim=16):
    return 1.0 / theta ** (torch.arange(0, head_dim, 2, dtype=torch.float32) / head_dim)


def test_the_owning_expert_sets_the_rope_of_every_stream():
    mot = MoT({"u": owner("u", own=True), "a": toy("a", sees=["u"])})
    torch.testing.assert_close(mot.rope.inv_freq, inv_freq(1e4))
    assert mot.rope.sections == (4, 2, 2)


def test_without_an_owner_the_default_applies():
    mot = MoT({"a": toy("a")})
    torch.testing.assert_close(mot.rope.inv_freq, inv_freq(5e6))
    assert mot.rope.sections == (4, 2, 2)  # head_dim 16: 8 pairs, h and w a third each, t the rest


def test_a_disagreeing_setting_is_refused_naming_the_expert():
    with pytest.raises(ValueError, match=r"experts.u: its RoPE \(theta 10000.0.*differs from the MoT's \(theta 5000000.0"):
        MoT({"u": owner("u", own=True)}, MoTConfig(rope_theta=5e6))
    with pytest.raises(ValueError, match=r"experts.p: its RoPE"):
        MoT({"u": owner("u", own=True), "p": owner("p", RotarySpec(1e4, (2, 3, 3)), sees=["u"])})
    MoT({"u": owner("u", own=True)}, MoTConfig(rope_theta=1e4, mrope_section=[4, 2, 2]))  # agreeing is fine
