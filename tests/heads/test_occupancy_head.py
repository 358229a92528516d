import pytest
import torch
import torch.nn.functional as F

from vlga.heads.occupancy import OccupancyHead, coarse_occupancy, occupancy_loss


def test_coarse_targets_any_occupied_and_unknown_blocks():
    occ = torch.zeros(1, 4, 4, dtype=torch.uint8)
    occ[0, 0, 1] = 1  # top-left block occupied
    occ[0, 3, 3] = 255  # bottom-right block unknown
    occ[0, 2, 3] = 1
    target, known = coarse_occupancy(occ, 2)
    assert target.tolist() == [[[1.0, 0.0], [0.0, 1.0]]]
    assert known.tolist() == [[[True, True], [True, False]]]


def test_loss_is_mean_bce_over_known_cells():
    occ = torch.tensor([[[1, 0], [255, 0]]], dtype=torch.uint8)
    logits = torch.tensor([[[2.0, -1.0], [5.0, 0.5]]])
    expected = (
        F.softplus(torch.tensor(-2.0)) + F.softplus(torch.tensor(-1.0)) + F.softplus(torch.tensor(0.5))
    ) / 3
    assert occupancy_loss(logits, occ).item() == pytest.approx(expected.item(), rel=1e-5)


def test_query_grid_layout_row_major():
    head = OccupancyHead(8, num_queries=4, cells_per_query=2)
    with torch.no_grad():
        head.proj.weight.zero_()
        head.proj.bias.zero_()
        head.proj.weight[:, 0] = 1.0
    q = torch.zeros(1, 4, 8)
    q[0, 1, 0] = 3.0  # query (row 0, col 1)
    out = head(q)
    assert out.shape == (1, 4, 4)
    assert (out[0, 0:2, 2:4] == 3.0).all() and out.sum().item() == pytest.approx(12.0)


def test_non_square_query_count_is_rejected():
    with pytest.raises(ValueError, match="perfect square"):
        OccupancyHead(8, 6, 2)
