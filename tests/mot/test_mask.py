"""Mask behaviour by perturbation: what a stream may not see cannot change its outputs."""

import pytest
import torch

from toy import LENGTHS, batch, changed, run, toy, vlga_like
from vlga.mot import MoT, MoTConfig
from vlga.mot.mask import TokenMeta, VisibilityRules, dense_mask

@pytest.mark.parametrize("stream", ["g", "a"])
def test_g_and_a_never_reach_u_or_p(stream):
    mot, b = vlga_like(), batch()
    base = run(mot, b)
    b2 = dict(b, **{stream: b[stream] + torch.randn_like(b[stream])})
    out = run(mot, b2)
    assert not changed(base["u"], out["u"]) and not changed(base["p"], out["p"])
    assert changed(base[stream], out[stream])  # the perturbation was real
    if stream == "g":
        assert changed(base["a"], out["a"])  # A sees G
    else:
        assert not changed(base["g"], out["g"])  # nothing but A sees A


def test_u_is_causal_and_p_sees_u():
    mot, b = vlga_like(), batch()
    base = run(mot, b)
    b2 = dict(b, u=b["u"].clone())
    b2["u"][:, 3] += 1.0
    out = run(mot, b2)
    assert not changed(base["u"][:, :3], out["u"][:, :3])  # earlier U tokens cannot see token 3
    assert changed(base["u"][:, 3:], out["u"][:, 3:])
    assert all(changed(base[n], out[n]) for n in "pga")


def test_padded_token_changes_nothing():
    mot, b = vlga_like(), batch()
    base = run(mot, b)
    b2 = dict(b, u=b["u"].clone())
    b2["u"][1, 4:] += 5.0  # sample 1's U tokens 4, 5 are padding
    out = run(mot, b2)
    for n in "upga":
        valid = torch.ones(2, LENGTHS[n], dtype=torch.bool)
        if n == "u":
            valid = b["u_valid"]
        assert not changed(base[n][valid], out[n][valid])
    assert not changed(base["u"][0], out["u"][0])


def test_block_causal_by_segment():
    mot = MoT({"s": toy("s", pattern="block_causal")}, MoTConfig(rope_theta=1e4))
    x = torch.randn(1, 6, 8)
    seg = torch.tensor([[0, 0, 1, 1, 2, 2]])
    base = run(mot, {"s": x, "s_segment": seg})["s"]
    x2 = x.clone()
    x2[:, 3] += 1.0  # segment 1
    out = run(mot, {"s": x2, "s_segment": seg})["s"]
    assert not changed(base[:, :2], out[:, :2])  # segment 0 cannot see segment 1
    assert changed(base[:, 2], out[:, 2])  # token 2 sees token 3: same segment, bidirectional inside
    assert changed(base[:, 4:], out[:, 4:])


def test_dense_mask_table():
    rules = VisibilityRules.build(["u", "p", "g", "a"], {"u": (), "p": ("u",), "g": ("u", "p"), "a": ("u", "p", "g")},
                                  {"u": "causal", "p": "bidirectional", "g": "bidirectional", "a": "bidirectional"})
    expert = torch.tensor([[0, 0, 1, 2, 3]])
    meta = TokenMeta(expert, torch.tensor([[0, 1, 0, 0, 0]]), torch.zeros(1, 5, dtype=torch.long),
                     torch.ones(1, 5, dtype=torch.bool))
    want = torch.tensor([[1, 0, 0, 0, 0],
                         [1, 1, 0, 0, 0],
                         [1, 1, 1, 0, 0],
                         [1, 1, 1, 1, 0],
                         [1, 1, 1, 1, 1]], dtype=torch.bool)
    assert torch.equal(dense_mask(rules, meta, meta, 0)[0, 0], want)


def test_build_errors_name_the_problem():
    with pytest.raises(ValueError, match="num_heads"):
        MoT({"u": toy("u"), "p": toy("p", sees=["u"], num_heads=8)})
    with pytest.raises(ValueError, match="'p' sees 'x'"):
        MoT({"u": toy("u"), "p": toy("p", sees=["x"])})
    with pytest.raises(ValueError, match="comes after it"):
        MoT({"p": toy("p", sees=["u"]), "u": toy("u")})


def test_dense_mask_equals_the_rules_pair_by_pair():
    """Random metadata (three patterns, cross-stream sees, padding, segments, a prefix offset) against the
    rules applied to each (query, key) pair in plain Python."""
    names = ["u", "p", "g", "a"]
    sees = {"u": (), "p": ("u",), "g": ("u", "p"), "a": ("u", "g")}
    patterns = {"u": "causal", "p": "bidirectional", "g": "block_causal", "a": "block_causal"}
    rules = VisibilityRules.build(names, sees, patterns)
    gen = torch.Generator().manual_seed(0)

    def meta(n: int) -> TokenMeta:
        return TokenMeta(torch.randint(0, 4, (2, n), generator=gen), torch.randint(0, 6, (2, n), generator=gen),
                         torch.randint(0, 3, (2, n), generator=gen), torch.rand(2, n, generator=gen) > 0.2)

    q, k, offset = meta(7), meta(12), 3
    got = dense_mask(rules, q, k, offset)
    assert got.shape == (2, 1, 7, 12)
    for b in range(2):
        for i in range(7):
            for j in range(12):
                qe, ke = names[q.expert[b, i]], names[k.expert[b, j]]
                if qe == ke:
                    rule = {"causal": k.order[b, j] <= q.order[b, i], "bidirectional": True,
                            "block_causal": k.segment[b, j] <= q.segment[b, i]}[patterns[qe]]
                else:
                    rule = ke in sees[qe]
                want = bool(rule and k.valid[b, j]) or j == i + offset
                assert bool(got[b, 0, i, j]) == want, (b, i, j)
