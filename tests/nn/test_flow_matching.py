import pytest
import torch

from vlga.nn.flow_matching import euler_sample, interpolate, sample_time, training_point
from vlga.nn.time_embedding import sinusoidal_time_embedding


def test_interpolant_endpoints_and_its_time_derivative_is_eps_minus_a():
    a, eps = torch.randn(3, 6, 2), torch.randn(3, 6, 2)
    assert torch.allclose(interpolate(a, eps, torch.zeros(3)), a)
    assert torch.allclose(interpolate(a, eps, torch.ones(3)), eps)
    t = torch.tensor([0.2, 0.5, 0.9])
    assert torch.allclose(interpolate(a, eps, t)[1], 0.5 * eps[1] + 0.5 * a[1])
    h = 1e-3
    finite_diff = (
        interpolate(a.double(), eps.double(), t.double() + h)
        - interpolate(a.double(), eps.double(), t.double())
    ) / h
    assert torch.allclose(finite_diff, (eps - a).double(), atol=1e-6)


def test_time_is_scaled_beta_in_range_with_the_right_mean():
    torch.manual_seed(1)
    t = sample_time(40_000, 1.5, 1.0, 0.001, torch.device("cpu"))
    assert t.min() >= 0.001 and t.max() <= 1.0
    assert t.mean().item() == pytest.approx(0.001 + 0.999 * 1.5 / 2.5, abs=0.005)


def test_euler_constant_field_reaches_the_exact_endpoint():
    x1 = torch.randn(4, 6, 2)
    c = torch.randn(4, 6, 2)
    assert torch.allclose(euler_sample(lambda x, t: c, x1, 10), x1 - c, atol=1e-6)


def test_euler_linear_fields_match_their_closed_forms():
    x1 = torch.randn(2, 6, 2, dtype=torch.float64)
    # dx/dt = x: each step multiplies by (1 − 1/n).
    assert torch.allclose(euler_sample(lambda x, t: x, x1, 10), x1 * 0.9**10)
    # dx/dt = t evaluated at t = 1, 0.9, ..., 0.1: x0 = x1 − 0.1 · 5.5.
    got = euler_sample(lambda x, t: t[:, None, None].expand_as(x), x1, 10)
    assert torch.allclose(got, x1 - 0.55)
    # One step is plain x1 − v(x1, 1).
    assert torch.allclose(euler_sample(lambda x, t: 2 * x + t[:, None, None], x1, 1), x1 - (2 * x1 + 1))


def test_time_embedding_layout():
    emb = sinusoidal_time_embedding(torch.tensor([0.0, 1.0]), 8, 4e-3, 4.0)
    assert emb.shape == (2, 8)
    assert torch.allclose(emb[0], torch.tensor([0.0] * 4 + [1.0] * 4))
    # The longest period (4) at t = 1 is a quarter turn: sin = 1, cos = 0.
    assert emb[1, 3].item() == pytest.approx(1.0, abs=1e-6) and emb[1, 7].item() == pytest.approx(
        0.0, abs=1e-6
    )


def test_training_point_draws_noise_then_time_and_lies_on_the_path():
    actions = torch.randn(4, 6, 2)
    torch.manual_seed(3)
    noise, t, x_t = training_point(actions, 1.5, 1.0, 0.001)
    torch.manual_seed(3)
    expected_noise = torch.randn_like(actions)
    expected_t = sample_time(4, 1.5, 1.0, 0.001, actions.device)
    torch.testing.assert_close(noise, expected_noise)
    torch.testing.assert_close(t, expected_t)
    torch.testing.assert_close(x_t, t[:, None, None] * noise + (1 - t[:, None, None]) * actions)
