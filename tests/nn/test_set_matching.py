import math

import pytest
import torch

from vlga.heads.detection import box_residual
from vlga.nn.focal_loss import focal_class_cost, sigmoid_focal_loss
from vlga.nn.matching import hungarian_match
from vlga.nn.set_loss import set_loss


def test_hungarian_picks_the_obvious_assignment():
    cost = torch.tensor([[9.0, 0.1, 9.0], [9.0, 9.0, 9.0], [0.2, 9.0, 9.0], [9.0, 9.0, 0.3]])
    q, g = hungarian_match(cost)
    assert dict(zip(g.tolist(), q.tolist())) == {0: 2, 1: 0, 2: 3}


def test_hungarian_prefers_the_global_optimum_over_greedy():
    # Greedy would take (0, 0) = 1 and then pay 10; the optimum is 2 + 2.
    cost = torch.tensor([[1.0, 2.0], [2.0, 10.0]])
    q, g = hungarian_match(cost)
    assert dict(zip(g.tolist(), q.tolist())) == {0: 1, 1: 0}


def _focal_by_hand(logit: float, target: int, alpha: float = 0.25, gamma: float = 2.0) -> float:
    """Lin et al. 2017, eq. 5: FL(p_t) = -alpha_t (1 - p_t)^gamma log(p_t), in plain floats."""
    p = 1.0 / (1.0 + math.exp(-logit))
    p_t, alpha_t = (p, alpha) if target == 1 else (1.0 - p, 1.0 - alpha)
    return -alpha_t * (1.0 - p_t) ** gamma * math.log(p_t)


@pytest.mark.parametrize("alpha, gamma", [(0.25, 2.0), (0.5, 0.0), (0.9, 3.0)])
def test_focal_loss_equals_the_papers_formula(alpha, gamma):
    logits = [-4.0, -1.0, 0.0, 0.5, 2.0, 6.0]
    for target in (0, 1):
        got = sigmoid_focal_loss(torch.tensor(logits, dtype=torch.float64),
                                 torch.full((len(logits),), float(target), dtype=torch.float64), alpha, gamma)
        want = [_focal_by_hand(x, target, alpha, gamma) for x in logits]
        assert got.tolist() == pytest.approx(want, rel=1e-12)
    # gamma = 0, alpha = 0.5 is half the binary cross-entropy: log 2 / 2 at logit 0.
    assert _focal_by_hand(0.0, 1, 0.5, 0.0) == pytest.approx(math.log(2) / 2)


def test_focal_cost_is_the_difference_of_focal_losses():
    logits = torch.randn(5, 4)
    labels = torch.tensor([2, 0])
    cost = focal_class_cost(logits, labels)
    for m, c in enumerate(labels.tolist()):
        pos = sigmoid_focal_loss(logits[:, c], torch.ones(5))
        neg = sigmoid_focal_loss(logits[:, c], torch.zeros(5))
        assert torch.allclose(cost[:, m], pos - neg, atol=1e-5)


def test_set_loss_is_zero_for_a_permuted_exact_prediction_and_exact_for_an_offset():
    gt = torch.tensor(
        [[[1.0, 2.0, 0, 1, 1, 1, 0.5, 0, 0], [10.0, -3.0, 0, 2, 4, 1.5, -1.0, 1, 0], [0.0] * 9]]
    )
    mask = torch.tensor([[True, True, False]])
    labels = torch.tensor([[1, 3, 0]])
    preds = torch.full((1, 4, 9), 50.0)
    preds[0, 3], preds[0, 0] = gt[0, 0], gt[0, 1]
    logits = torch.zeros(1, 4, 5)
    assert set_loss(logits, preds, labels, gt, mask, 0.0, 1.0, box_residual).item() == pytest.approx(
        0.0, abs=1e-6
    )
    preds[0, 0, 0] += 1.0
    assert set_loss(logits, preds, labels, gt, mask, 0.0, 1.0, box_residual).item() == pytest.approx(0.5)
    # Classification part: focal of all-zero logits with two positives, over two objects.
    # At logit 0 (p = 1/2): 0.25 * (1/2)^2 * log 2 per positive, 0.75 * (1/2)^2 * log 2 per negative.
    expected = (2 * 0.25 + (4 * 5 - 2) * 0.75) * 0.25 * math.log(2) / 2
    assert set_loss(logits, preds, labels, gt, mask, 1.0, 0.0).item() == pytest.approx(expected, rel=1e-5)


def test_yaw_residual_wraps():
    a = torch.zeros(9)
    b = torch.zeros(9)
    a[6], b[6] = 3.1, -3.1
    assert box_residual(a, b)[6].item() == pytest.approx(2 * math.pi - 6.2, abs=1e-5)


def test_more_objects_than_queries_match_the_cheapest():
    cost = torch.tensor([[5.0, 0.5, 9.0], [0.1, 7.0, 8.0]])
    q, g = hungarian_match(cost)
    assert dict(zip(g.tolist(), q.tolist())) == {0: 1, 1: 0}
