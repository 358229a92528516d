import torch

from vlga.metrics.baselines import constant_velocity_plan


def test_constant_velocity_plan():
    plan = constant_velocity_plan(torch.tensor([[1.0, 4.0], [0.0, -2.0]]))
    assert plan.shape == (2, 6, 2)
    assert torch.allclose(plan[0, :, 1], torch.tensor([2.0, 4.0, 6.0, 8.0, 10.0, 12.0]))
    assert torch.allclose(plan[0, 2], torch.tensor([1.5, 6.0]))
    assert torch.allclose(plan[1, -1], torch.tensor([0.0, -6.0]))
    assert constant_velocity_plan(torch.ones(1, 2), steps=3, dt=1.0)[0, :, 0].tolist() == [1.0, 2.0, 3.0]
