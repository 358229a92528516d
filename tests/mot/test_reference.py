"""The MoT equals a plain per-expert computation written here from the paper's description alone."""

import math

import torch
import torch.nn.functional as F

from toy import toy
from vlga.mot import MoT, MoTConfig


def rms(x, w, eps=1e-6):
    return w * (x / torch.sqrt(x.pow(2).mean(-1, keepdim=True) + eps))


def rope_1d(x, pos, theta):
    # x (H, N, Dh): rotate pairs (i, i + Dh/2) by pos * theta^(-2i/Dh)
    dh = x.shape[-1]
    freq = theta ** (-torch.arange(0, dh, 2, dtype=torch.float64) / dh)
    ang = pos[:, None].double() * freq[None]
    cos, sin = ang.cos(), ang.sin()
    x1, x2 = x[..., : dh // 2], x[..., dh // 2:]
    return torch.cat([x1 * cos - x2 * sin, x2 * cos + x1 * sin], dim=-1)


def reference(experts, order, inputs, valid, theta):
    """One sample, float64, explicit loops: tokens of all experts in order, joint softmax under the table."""
    names = list(order)
    xs = {n: experts[n].inp.double()(inputs[n]) for n in names}
    lengths = [xs[n].shape[0] for n in names]
    owner = sum(([i] * l for i, l in enumerate(lengths)), [])
    local = sum((list(range(l)) for l in lengths), [])
    ok_key = torch.cat([valid[n] for n in names])
    total = sum(lengths)
    allowed = torch.zeros(total, total, dtype=torch.bool)
    for qi in range(total):
        for ki in range(total):
            qn, kn = names[owner[qi]], names[owner[ki]]
            if qn == kn:
                vis = experts[qn].pattern != "causal" or local[ki] <= local[qi]
            else:
                vis = kn in experts[qn].sees
            allowed[qi, ki] = (vis and bool(ok_key[ki])) or qi == ki
    pos = torch.arange(total)  # every toy stream continues 1-D ids in order
    for li in range(experts[names[0]].config.num_layers):
        qs, ks, vs = [], [], []
        for n in names:
            layer = experts[n].layers[li].double()
            a = layer.self_attn
            h = rms(xs[n], layer.input_layernorm.weight)
            q = a.q_proj(h).view(h.shape[0], a.num_heads, a.head_dim).transpose(0, 1)
            k = a.k_proj(h).view(h.shape[0], a.num_kv_heads, a.head_dim).transpose(0, 1)
            v = a.v_proj(h).view(h.shape[0], a.num_kv_heads, a.head_dim).transpose(0, 1)
            qs.append(rms(q, a.q_norm.weight))
            ks.append(rms(k, a.k_norm.weight))
            vs.append(v)
        q, k, v = torch.cat(qs, 1), torch.cat(ks, 1), torch.cat(vs, 1)
        q, k = rope_1d(q, pos, theta), rope_1d(k, pos, theta)
        rep = q.shape[0] // k.shape[0]
        k, v = k.repeat_interleave(rep, 0), v.repeat_interleave(rep, 0)
        scores = q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1])
        scores = scores.masked_fill(~allowed, float("-inf"))
        out = scores.softmax(-1) @ v  # (H, N, Dh)
        start = 0
        for n, length in zip(names, lengths):
            layer = experts[n].layers[li]
            o = out[:, start:start + length].transpose(0, 1).reshape(length, -1)
            x = xs[n] + layer.self_attn.o_proj(o)
            h = rms(x, layer.post_attention_layernorm.weight)
            m = layer.mlp
            xs[n] = x + m.down_proj(F.silu(m.gate_proj(h)) * m.up_proj(h))
            start += length
    return {n: rms(xs[n], experts[n].norm.weight) for n in names}


def test_mot_matches_independent_reference():
    experts = {"u": toy("u", pattern="causal"), "p": toy("p", sees=["u"], hidden=24, ffn=40),
               "g": toy("g", sees=["u", "p"], hidden=40), "a": toy("a", sees=["u", "p", "g"], hidden=16)}
    theta = 10_000.0
    mot = MoT(experts, MoTConfig(rope_theta=theta))
    lengths = {"u": 6, "p": 4, "g": 5, "a": 3}
    batch = {n: torch.randn(2, l, 8) for n, l in lengths.items()}
    batch["g_valid"] = torch.tensor([[True] * 5, [True, True, True, False, False]])
    with torch.no_grad():
        got = mot({n: e.embed(batch, {}) for n, e in experts.items()}).hidden
        for b in range(2):
            inputs = {n: batch[n][b].double() for n in lengths}
            valid = {n: batch.get(n + "_valid", torch.ones(2, lengths[n], dtype=torch.bool))[b] for n in lengths}
            want = reference(experts, ["u", "p", "g", "a"], inputs, valid, theta)
            for n in lengths:
                keep = valid[n]
                torch.testing.assert_close(got[n][b][keep].double(), want[n][keep], atol=2e-5, rtol=1e-4)
