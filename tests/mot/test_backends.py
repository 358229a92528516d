"""SDPA (dense boolean mask) and FlexAttention (block mask) evaluate the same rules."""

import warnings

import pytest
import torch

from toy import batch, run, vlga_like
import vlga.mot.attention as attention_module
from vlga.mot.mask import VisibilityRules


def test_flex_equals_sdpa():
    sdpa, flex = vlga_like("sdpa"), vlga_like("flex")
    flex.load_state_dict(sdpa.state_dict())
    b = batch(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got, want = run(flex, b), run(sdpa, b)
    for n in want:
        torch.testing.assert_close(got[n], want[n], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("padded", [False, True])
def test_rows_split_by_stream_equal_one_masked_call(padded):
    """split_rows: U (causal) over its own keys without a mask, P / G over the keys before them without one,
    A (sees not P) under its rows of the mask; padding in U keeps masks where it hides keys. Equal outputs."""
    mot = vlga_like()
    mot.experts["a"].config.sees = ["u", "g"]  # A skips P: its rows are neither all True nor causal
    mot.rules = VisibilityRules.build(mot.names, {n: e.sees for n, e in mot.experts.items()},
                                      {n: e.pattern for n, e in mot.experts.items()})
    b = batch(4)
    if not padded:
        b["u_valid"] = torch.ones_like(b["u_valid"])
    with torch.no_grad():
        streams = {n: e.embed(b, {}) for n, e in mot.experts.items()}
        call = mot.prepare(streams, split_rows=True)
        want, got = mot(streams).hidden, mot(streams, plan=call).hidden
    blocks = [(x.start, x.stop, x.keys, x.mask is None, x.causal) for x in call.attention.blocks]
    # U rows see keys 0..5, P rows 0..9, G rows 0..14, A rows all 18 (its own keys come last)
    first = [(0, 6, 6, True, True)] if not padded else [(0, 6, 6, False, False)]
    full_p_g = [(6, 10, 10, not padded, False), (10, 15, 15, not padded, False)]
    assert blocks == first + full_p_g + [(15, 18, 18, False, False)]
    for n in want:
        torch.testing.assert_close(got[n], want[n], atol=1e-6, rtol=1e-5)


def test_a_split_plan_is_reused_while_the_metadata_repeats(monkeypatch):
    """The agent's prefix repeats its mask whenever the prompt's length does: prepare builds the split plan once
    for equal metadata and again for other metadata of the same shapes (here U without its padding)."""
    built = []
    dense_mask = attention_module.dense_mask
    monkeypatch.setattr(attention_module, "dense_mask", lambda *a: built.append(1) or dense_mask(*a))
    mot = vlga_like()
    b = batch(4)
    with torch.no_grad():
        padded = mot.prepare({n: e.embed(b, {}) for n, e in mot.experts.items()}, split_rows=True)
        again = mot.prepare({n: e.embed(b, {}) for n, e in mot.experts.items()}, split_rows=True)
        assert len(built) == 1 and again.attention is padded.attention
        b["u_valid"] = torch.ones_like(b["u_valid"])
        unpadded = mot.prepare({n: e.embed(b, {}) for n, e in mot.experts.items()}, split_rows=True)
    assert len(built) == 2
    # U without padding runs causally with no mask; with it, under its rows of the mask
    assert [(x.start, x.stop, x.keys, x.mask is None, x.causal) for x in (padded.attention.blocks[0],
            unpadded.attention.blocks[0])] == [(0, 6, 6, False, False), (0, 6, 6, True, True)]
