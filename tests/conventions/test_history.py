"""UniDriveVLA's past layout from the batch's, on pasts whose answers are worked out by hand.

The batch holds the origin at -2.0, -1.5, -1.0, -0.5 s; UniDriveVLA reads it at -1.5, -1.0, -0.5, 0 s, a
missing position one step (the next later position's step to its successor) before that later one. The
golden from UniDriveVLA's own loading code on a written scene is tests/data/test_unidrivevla_history.py.
"""

from __future__ import annotations

import pytest
import torch

from vlga.conventions.history import history_from_batch, unidrivevla_history

PAST = torch.tensor([[[0.5, -7.0], [0.4, -5.0], [0.2, -3.0], [0.1, -1.0]]])  # -2.0 ... -0.5 s, metres
NEXT = torch.tensor([[-0.1, 1.5]])  # +0.5 s


@pytest.mark.parametrize(
    "mask, expected",
    [
        # Every keyframe there: the last three, then the origin now.
        ([1, 1, 1, 1], [[0.4, -5.0], [0.2, -3.0], [0.1, -1.0], [0.0, 0.0]]),
        # -2.0 s missing: not read.
        ([0, 1, 1, 1], [[0.4, -5.0], [0.2, -3.0], [0.1, -1.0], [0.0, 0.0]]),
        # -1.5 s missing: the -1.0 s position minus its step (0.2 -> 0.1, -3 -> -1) to -0.5 s.
        ([0, 0, 1, 1], [[0.3, -5.0], [0.2, -3.0], [0.1, -1.0], [0.0, 0.0]]),
        # Only -0.5 s: its step to now, (-0.1, 1.0), repeated backwards.
        ([0, 0, 0, 1], [[0.3, -3.0], [0.2, -2.0], [0.1, -1.0], [0.0, 0.0]]),
        # No past (a scene's first keyframe): the step to the next keyframe, repeated backwards.
        ([0, 0, 0, 0], [[0.3, -4.5], [0.2, -3.0], [0.1, -1.5], [0.0, 0.0]]),
    ],
)
def test_missing_positions_are_stepped_back_at_constant_velocity(mask, expected):
    out = unidrivevla_history(PAST, torch.tensor([mask], dtype=torch.bool), NEXT)
    torch.testing.assert_close(out, torch.tensor([expected]), atol=1e-6, rtol=0)


def test_the_batch_gives_the_next_position_only_where_the_future_step_exists():
    batch = {"ego_past_traj": torch.zeros(2, 4, 2), "ego_past_mask": torch.zeros(2, 4, dtype=torch.bool),
             "ego_fut_traj": torch.tensor([[[0.0, 2.0]] * 6, [[0.0, 2.0]] * 6]),
             "ego_fut_mask": torch.tensor([[True] * 6, [False] * 6])}
    out = history_from_batch(batch, "unidrivevla")
    torch.testing.assert_close(out[0], torch.tensor([[0.0, -6.0], [0.0, -4.0], [0.0, -2.0], [0.0, 0.0]]))
    torch.testing.assert_close(out[1], torch.zeros(4, 2))  # a one-keyframe scene: UniDriveVLA's diff is 0
    # Without the future (the closed-loop agent's batch) and without a mask (all valid).
    torch.testing.assert_close(history_from_batch({"ego_past_traj": PAST}, "unidrivevla"),
                               torch.cat([PAST[:, 1:], torch.zeros(1, 1, 2)], dim=1))
    torch.testing.assert_close(history_from_batch({"ego_past_traj": PAST}, "batch"), PAST)
    with pytest.raises(ValueError, match="history_layout: expected one of unidrivevla, batch"):
        history_from_batch({"ego_past_traj": PAST}, "UniDriveVLA")
