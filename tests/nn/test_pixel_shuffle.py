import pytest
import torch

from vlga.nn.pixel_shuffle import shuffle_grid, unshuffle_grid


def test_round_trip_both_ways():
    x = torch.randn(2, 3, 6, 8, 5)
    assert torch.equal(shuffle_grid(unshuffle_grid(x, 2), 2), x)
    y = torch.randn(2, 4, 5, 3 * 3 * 4)
    assert torch.equal(unshuffle_grid(shuffle_grid(y, 3), 3), y)


def test_unshuffle_groups_each_cell_row_major():
    x = torch.arange(4 * 4, dtype=torch.float32).reshape(4, 4, 1)  # value = 4·row + col
    out = unshuffle_grid(x, 2)
    assert out.shape == (2, 2, 4)
    assert out[0, 1].tolist() == [2.0, 3.0, 6.0, 7.0]
    assert out[1, 0].tolist() == [8.0, 9.0, 12.0, 13.0]


def test_shuffle_matches_torch_pixel_shuffle_for_one_channel():
    x = torch.randn(2, 3, 5, 16)  # (B, h, w, r²) with r = 4
    ours = shuffle_grid(x, 4)[..., 0]
    ref = torch.nn.functional.pixel_shuffle(x.permute(0, 3, 1, 2), 4)[:, 0]
    assert torch.equal(ours, ref)


def test_indivisible_grid_is_rejected():
    with pytest.raises(ValueError, match="not divisible"):
        unshuffle_grid(torch.zeros(3, 4, 1), 2)
