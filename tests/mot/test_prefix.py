"""Prefix K/V caching and stage-aware execution equal the full joint computation."""

import torch

from toy import batch, vlga_like


def streams(mot, b, names):
    return {n: mot.experts[n].embed(b, {}) for n in names}


@torch.no_grad()
def test_cached_suffix_equals_full_recompute():
    mot, b = vlga_like(), batch()
    full = mot(streams(mot, b, "upga")).hidden
    prefix = mot(streams(mot, b, "upg"), keep_kv=True).prefix
    assert prefix.experts == ("u", "p", "g")
    a1 = mot(streams(mot, b, "a"), prefix=prefix).hidden["a"]
    torch.testing.assert_close(a1, full["a"], atol=1e-6, rtol=1e-5)
    # The prefix is immutable: running A again with other inputs and then the originals gives the same answer.
    other = dict(b, a=torch.randn_like(b["a"]))
    mot(streams(mot, other, "a"), prefix=prefix)
    a2 = mot(streams(mot, b, "a"), prefix=prefix).hidden["a"]
    assert torch.equal(a1, a2)


@torch.no_grad()
def test_two_level_prefix_equals_full():
    mot, b = vlga_like(), batch(1)
    full = mot(streams(mot, b, "upga")).hidden
    up = mot(streams(mot, b, "up"), keep_kv=True).prefix
    rest = mot(streams(mot, b, "ga"), prefix=up).hidden
    for n in "ga":
        torch.testing.assert_close(rest[n], full[n], atol=1e-6, rtol=1e-5)


def test_geometry_stage_skips_action_and_prefix_needs_no_autograd():
    mot, b = vlga_like(), batch(2)
    assert mot.closure({"g"}) == ["u", "p", "g"]
    assert mot.closure({"a"}) == ["u", "p", "g", "a"]
    for n in "up":
        mot.experts[n].requires_grad_(False)
    with torch.no_grad():
        prefix = mot(streams(mot, b, "up"), keep_kv=True).prefix
    assert not any(k.requires_grad for k in prefix.keys)
    g = mot(streams(mot, b, "g"), prefix=prefix).hidden["g"]
    with torch.no_grad():
        full = mot(streams(mot, b, "upga")).hidden["g"]
    torch.testing.assert_close(g.detach(), full, atol=1e-6, rtol=1e-5)
    g.sum().backward()
    assert all(p.grad is not None for p in mot.experts["g"].parameters())
    assert all(p.grad is None for n in "upa" for p in mot.experts[n].parameters())


def test_running_an_expert_without_what_it_sees_fails():
    mot, b = vlga_like(), batch()
    import pytest

    with pytest.raises(ValueError, match="sees"):
        mot(streams(mot, b, "ga"))


@torch.no_grad()
def test_cached_step_compiles_as_one_graph():
    """No in-place cache mutation and no data-dependent Python: the per-step A call traces without breaks."""
    mot, b = vlga_like(), batch(4)
    prefix = mot(streams(mot, b, "upg"), keep_kv=True).prefix

    def step(x):
        return mot({"a": mot.experts["a"].embed({"a": x}, {})}, prefix=prefix).hidden["a"]

    compiled = torch.compile(step, backend="aot_eager", fullgraph=True)
    for shift in (0.0, 1.0):
        torch.testing.assert_close(compiled(b["a"] + shift), step(b["a"] + shift))
