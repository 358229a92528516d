"""The seed of a training micro-batch: its own for every (run seed, rank, step, micro-batch), the same on a rerun."""

import itertools

import pytest
import torch

from vlga.training.seeding import micro_batch_seed

TUPLES = list(itertools.product(range(2), range(8), range(16), range(16)))  # seed, rank, step, micro-batch


def test_every_tuple_has_its_own_seed_and_its_own_noise():
    seeds = [micro_batch_seed(*t) for t in TUPLES]
    assert len(set(seeds)) == len(TUPLES)
    assert all(0 <= s < 2**64 for s in seeds)
    # A sum would repeat: rank 1 of step 0 must not draw rank 0's step 1, nor micro-batch 1 rank 1's.
    assert len({micro_batch_seed(0, 1, 0, 0), micro_batch_seed(0, 0, 1, 0), micro_batch_seed(0, 0, 0, 1),
                micro_batch_seed(1, 0, 0, 0)}) == 4
    noise = set()
    for t in [(0, 0, 3, 0), (0, 0, 3, 1), (0, 1, 3, 0), (0, 1, 3, 1)]:  # one update, 2 ranks x 2 micro-batches
        torch.manual_seed(micro_batch_seed(*t))
        noise.add(tuple(torch.randn(4).tolist()))
    assert len(noise) == 4


def test_the_same_tuple_gives_the_same_seed():
    assert [micro_batch_seed(*t) for t in TUPLES[:50]] == [micro_batch_seed(*t) for t in TUPLES[:50]]
    # the run seed torch reports after seed_everything may use all 64 bits
    assert micro_batch_seed(2**64 - 1, 0, 0, 0) == micro_batch_seed(2**64 - 1, 0, 0, 0)


def test_a_negative_value_is_refused():
    with pytest.raises(ValueError, match="negative value in .*step -1"):
        micro_batch_seed(0, 0, -1, 0)
