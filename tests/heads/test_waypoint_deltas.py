import torch

from vlga.heads.waypoints import waypoints_to_deltas


def test_deltas_start_at_the_origin():
    wp = torch.tensor([[[1.0, 2.0], [1.5, 5.0], [3.0, 9.0]]])
    d = waypoints_to_deltas(wp)
    assert d.tolist() == [[[1.0, 2.0], [0.5, 3.0], [1.5, 4.0]]]
