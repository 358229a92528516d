"""QuantizedLinear against a float64 reference, within bounds derived from each format's rounding step."""

import pytest
import torch
from torch import nn

from vlga.backbones.dvgt2.encoder_block import MaskedKBiasLinear
from vlga.nn.quantized import QuantizedLinear

# float8_e4m3fn: 3 mantissa bits (a normal value rounds within 2^-4 of itself); subnormal spacing 2^-9.
FP8_REL, FP8_SUB = 2.0 ** -4, 2.0 ** -10


def layer(n_in: int, n_out: int, seed: int = 0) -> nn.Linear:
    torch.manual_seed(seed)
    lin = nn.Linear(n_in, n_out)
    with torch.no_grad():
        lin.weight.mul_(torch.linspace(0.1, 3.0, n_out)[:, None])  # channels of very different ranges
        lin.bias.normal_()
    return lin


def reference(x: torch.Tensor, lin: nn.Module) -> torch.Tensor:
    return x.double() @ lin.weight.detach().double().T + lin.bias.detach().double()


def test_int8_weight_only_error_is_within_half_a_step_per_weight():
    lin = layer(48, 24)
    x = torch.randn(5, 7, 48)
    q = QuantizedLinear.from_linear(lin, "int8")
    assert q.weight.dtype == torch.int8 and q.weight_scale.shape == (24,)
    # each weight rounds to within half its channel's step, the largest |w| of the channel / 127
    step = lin.weight.detach().double().abs().amax(1) / 127
    bound = x.double().abs().sum(-1, keepdim=True) * step / 2 + 1e-4
    err = (q(x).double() - reference(x, lin)).abs()
    assert (err <= bound).all()
    assert err.max() > 1e-4  # it did quantize


@pytest.mark.parametrize("n_in, n_out", [(48, 32), (9, 10)])  # FP8 matmul (sizes of 16) and the cast round trip
def test_fp8_error_is_within_the_rounding_of_weights_and_activations(n_in, n_out):
    lin = layer(n_in, n_out)
    x = torch.randn(6, n_in)
    q = QuantizedLinear.from_linear(lin, "fp8")
    assert q.weight.dtype == torch.float8_e4m3fn
    w, xd = lin.weight.detach().double(), x.double()
    dw = torch.maximum(FP8_REL * w.abs(), FP8_SUB * w.abs().amax(1, keepdim=True) / 448)
    dx = torch.maximum(FP8_REL * xd.abs(), FP8_SUB * xd.abs().amax(1, keepdim=True) / 448)
    # (x + dx)(w + dw) - xw, bounded term by term; the weight-only path has dx = 0 and stays inside it too
    bound = xd.abs() @ dw.T + dx @ w.abs().T + dx @ dw.T + 1e-4
    err = (q(x).double() - reference(x, lin)).abs()
    assert (err <= bound).all()
    assert err.max() > 1e-4


def test_int8_dynamic_error_is_within_weight_and_activation_steps():
    lin = layer(64, 32)
    x = torch.randn(10, 64)
    q = QuantizedLinear.from_linear(lin, "int8_dynamic")
    w, xd = lin.weight.detach().double(), x.double()
    dw = (w.abs().amax(1, keepdim=True) / 127).expand_as(w) / 2
    # activations: one affine 7-bit range over the tensor (reduce_range), a whole step allowed for the zero point
    dx = torch.full_like(xd, float(xd.max() - xd.min()) / 127)
    bound = xd.abs() @ dw.T + dx @ w.abs().T + dx @ dw.T + 1e-4
    err = (q(x).double() - reference(x, lin)).abs()
    assert (err <= bound).all()
    assert err.max() > 1e-4


def test_a_masked_bias_linear_keeps_its_effective_bias():
    torch.manual_seed(1)
    lin = MaskedKBiasLinear(16)
    with torch.no_grad():
        lin.bias.normal_()
    q = QuantizedLinear.from_linear(lin, "int8")
    assert set(q.state_dict()) == {"weight", "weight_scale", "bias"}
    assert torch.equal(q.bias[16:32], torch.zeros(16))  # DINOv3's key bias is masked to zero
    torch.testing.assert_close(q.bias, (lin.bias * lin.bias_mask).detach())


def test_a_linear_subclass_that_is_not_affine_in_its_weight_is_refused():
    class Doubled(nn.Linear):
        def forward(self, x):
            return 2 * super().forward(x)

    with pytest.raises(ValueError, match="Doubled is not affine in its weight"):
        QuantizedLinear.from_linear(Doubled(8, 8), "int8")


def test_a_dtype_cast_keeps_the_stored_format():
    q = QuantizedLinear.from_linear(layer(32, 16), "fp8")
    stored = q.weight.clone()
    q.to(torch.bfloat16)
    assert q.weight.dtype == torch.float8_e4m3fn and torch.equal(q.weight.float(), stored.float())
    assert q.weight_scale.dtype == torch.float32 and q.bias.dtype == torch.bfloat16
    assert q(torch.randn(2, 32, dtype=torch.bfloat16)).dtype == torch.bfloat16
