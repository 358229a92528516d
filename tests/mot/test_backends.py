"""SDPA (dense boolean mask) and FlexAttention (block mask) evaluate the same rules."""

import warnings

import torch

from toy import batch, run, vlga_like


def test_flex_equals_sdpa():
    sdpa, flex = vlga_like("sdpa"), vlga_like("flex")
    flex.load_state_dict(sdpa.state_dict())
    b = batch(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got, want = run(flex, b), run(sdpa, b)
    for n in want:
        torch.testing.assert_close(got[n], want[n], atol=1e-5, rtol=1e-5)
