"""A frozen linear layer with quantized weights: int8 or FP8 (float8_e4m3fn), one scale per output channel.

The stored weight ``weight`` (out, in) and ``weight_scale`` (out,) float32 approximate the float weight as
``weight * weight_scale[:, None]`` (symmetric, no zero point); ``bias`` (out,) stays float32. How the product
is computed depends on the mode and the device:

``int8``: weight-only int8. The weight is dequantized into the activations' dtype for each call, so the
    result differs from float only by the weight's rounding (at most ``weight_scale / 2`` per entry).
``int8_dynamic``: int8 weights and int8 activations (one scale per row, computed for each call), multiplied
    by the CPU's int8 GEMM (PyTorch's x86 / fbgemm quantized engine). CPU only; the packed form is built once,
    lazily, and is not part of the state dict.
``fp8``: FP8 weights and FP8 activations (one scale per row) through ``torch._scaled_mm`` where an FP8
    matmul exists (CUDA compute capability >= 8.9, PyTorch's CPU implementation) and both sizes are
    multiples of 16; elsewhere the weight is dequantized (a cast round trip: weight-only FP8 emulation).
"""

from __future__ import annotations

import functools
import warnings

import torch
import torch.nn.functional as F
from torch import Tensor, nn

#: mode -> (stored weight dtype, the largest stored magnitude).
QUANTIZED_DTYPES = {"int8": (torch.int8, 127.0), "int8_dynamic": (torch.int8, 127.0),
                    "fp8": (torch.float8_e4m3fn, 448.0)}
MODES = ("none", *QUANTIZED_DTYPES)
#: A zero row or channel keeps a tiny positive scale so dividing by it never makes NaNs.
_MIN_SCALE = 1e-12


def quantize_rows(x: Tensor, dtype: torch.dtype, qmax: float) -> tuple[Tensor, Tensor]:
    """x (R, C) float -> (q (R, C) ``dtype``, scale (R, 1) float32), ``q * scale ≈ x``, symmetric per row."""
    x = x.float()
    scale = (x.abs().amax(dim=-1, keepdim=True) / qmax).clamp_min(_MIN_SCALE)
    scaled = x / scale
    if dtype == torch.int8:
        return scaled.round().clamp(-qmax, qmax).to(torch.int8), scale
    return scaled.clamp(-qmax, qmax).to(dtype), scale


class QuantizedLinear(nn.Module):
    """``y = x W^T + b`` with ``W ≈ weight * weight_scale[:, None]``; x (..., in) -> y (..., out), the dtype
    of x. Holds buffers only (it never trains). Build one from a float layer with :meth:`from_linear`."""

    def __init__(self, in_features: int, out_features: int, bias: bool, mode: str):
        super().__init__()
        if mode not in QUANTIZED_DTYPES:
            raise ValueError(f"quantize: '{mode}' is not one of {', '.join(QUANTIZED_DTYPES)}")
        self.in_features, self.out_features, self.mode = in_features, out_features, mode
        dtype, self.qmax = QUANTIZED_DTYPES[mode]
        self.register_buffer("weight", torch.zeros(out_features, in_features, dtype=dtype))
        self.register_buffer("weight_scale", torch.ones(out_features))
        self.register_buffer("bias", torch.zeros(out_features) if bias else None)
        self._packed: tuple[Tensor, object] | None = None  # int8_dynamic's engine form, keyed by the weight
        #: FP8 matmuls take sizes in multiples of 16; other layers use the cast round trip.
        self.fp8_matmul = mode == "fp8" and not (in_features % 16 or out_features % 16)

    @staticmethod
    @torch.no_grad()
    def from_linear(linear: nn.Linear, mode: str) -> QuantizedLinear:
        """Quantize ``linear``'s weight per output channel. An ``nn.Linear`` subclass with its own forward
        (e.g. a masked bias) is accepted when it is affine in its stored weight; its effective bias is kept."""
        weight = linear.weight.detach()
        bias = linear.bias.detach().float() if linear.bias is not None else None
        if type(linear) is not nn.Linear:
            zero = weight.new_zeros(1, linear.in_features)
            effective = linear(zero)[0].float()
            # Its own generator: quantizing must not shift the global stream evaluation noise is drawn from.
            generator = torch.Generator(weight.device).manual_seed(0)
            probe = torch.randn(2, linear.in_features, generator=generator, device=weight.device).to(weight.dtype)
            if not torch.allclose(linear(probe).float(), F.linear(probe, weight).float() + effective,
                                  rtol=1e-4, atol=1e-4):
                raise ValueError(f"quantize: {type(linear).__name__} is not affine in its weight; "
                                 "it cannot be quantized as a linear layer")
            bias = effective if (bias is not None or effective.any()) else None
        layer = QuantizedLinear(linear.in_features, linear.out_features, bias is not None, mode)
        q, scale = quantize_rows(weight, layer.weight.dtype, layer.qmax)
        layer.weight.copy_(q)
        layer.weight_scale.copy_(scale[:, 0])
        if bias is not None:
            layer.bias.copy_(bias)
        return layer.to(weight.device)

    def dequantized(self, dtype: torch.dtype = torch.float32) -> Tensor:
        """The float weight (out, in) this layer computes with in the weight-only paths."""
        return (self.weight.float() * self.weight_scale[:, None]).to(dtype)

    def forward(self, x: Tensor) -> Tensor:
        lead, flat = x.shape[:-1], x.reshape(-1, self.in_features)
        if self.mode == "int8_dynamic":
            y = self._int8_dynamic(flat)
        elif self.mode == "fp8" and self.fp8_matmul and fp8_matmul_available(flat.device):
            y = self._fp8_scaled_mm(flat)
        else:
            bias = None if self.bias is None else self.bias.to(x.dtype)
            y = F.linear(flat, self.dequantized(x.dtype), bias)
        return y.reshape(*lead, self.out_features)

    def _fp8_scaled_mm(self, x: Tensor) -> Tensor:
        xq, x_scale = quantize_rows(x, torch.float8_e4m3fn, self.qmax)
        # CUDA's row-wise scaled matmul writes bf16 only; the CPU's writes float32.
        out_dtype = torch.bfloat16 if x.is_cuda else torch.float32
        y = torch._scaled_mm(xq, self.weight.t(), scale_a=x_scale, scale_b=self.weight_scale[None],
                             bias=None, out_dtype=out_dtype)
        return (y.float() + self.bias if self.bias is not None else y).to(x.dtype)

    def _int8_dynamic(self, x: Tensor) -> Tensor:
        if x.device.type != "cpu":
            raise ValueError(f"quantize: int8_dynamic runs on the CPU only (this input is on {x.device}); "
                             "use int8 or fp8 there")
        if self._packed is None or self._packed[0] is not self.weight:
            self._packed = (self.weight, _pack_int8(self.weight, self.weight_scale, self.bias))
        # reduce_range: 7-bit activations, since without VNNI the engine's 8-bit products overflow (measured)
        return torch.ops.quantized.linear_dynamic(x.float().contiguous(), self._packed[1], True).to(x.dtype)

    def _apply(self, fn, recurse=True):
        # Module.to(dtype) / .half() cast every floating buffer, FP8 included; the stored format is kept (FP8
        # values are exact in bf16 / fp16 / fp32, so the round trip changes nothing) and the scales stay fp32.
        dtype = self.weight.dtype
        super()._apply(fn, recurse)
        self.weight = self.weight.to(dtype)
        self.weight_scale = self.weight_scale.float()
        self._packed = None
        return self

    def extra_repr(self) -> str:
        return (f"in_features={self.in_features}, out_features={self.out_features}, "
                f"bias={self.bias is not None}, mode={self.mode}")


def _pack_int8(weight: Tensor, scale: Tensor, bias: Tensor | None):
    """The x86 / fbgemm engine's packed per-channel int8 weight (its quantized-tensor API is deprecated in
    favour of torchao; it is the CPU int8 GEMM PyTorch itself ships)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        zero_points = torch.zeros_like(scale, dtype=torch.long)
        q = torch._make_per_channel_quantized_tensor(weight, scale.double(), zero_points, 0)
    return torch.ops.quantized.linear_prepack(q, None if bias is None else bias.float())


@functools.cache
def fp8_matmul_available(device: torch.device) -> bool:
    """Whether ``torch._scaled_mm`` multiplies FP8 on ``device`` (probed once per device)."""
    if device.type == "cuda" and torch.cuda.get_device_capability(device) < (8, 9):
        return False
    try:
        a = torch.ones(16, 16, device=device).to(torch.float8_e4m3fn)
        one = torch.ones(1, 1, device=device)
        torch._scaled_mm(a, a.t(), scale_a=one.expand(16, 1).contiguous(),
                         scale_b=one.expand(1, 16).contiguous(),
                         out_dtype=torch.bfloat16 if device.type == "cuda" else torch.float32)
        return True
    except (RuntimeError, NotImplementedError):
        return False
