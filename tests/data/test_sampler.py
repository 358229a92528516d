"""The epoch sampler's state: a stateful loader restored mid-epoch continues that epoch's order, even when
the epoch is set only after the loader's state is loaded (as Lightning does on resume)."""

import torch
from torchdata.stateful_dataloader import StatefulDataLoader

from vlga.data.sampler import EpochShuffleSampler


def loader() -> StatefulDataLoader:
    return StatefulDataLoader(list(range(10)), batch_size=2, sampler=EpochShuffleSampler(10, seed=3),
                              drop_last=True)


def test_restored_mid_epoch_continues_that_epochs_order():
    straight = loader()
    straight.sampler.set_epoch(2)
    expected = [b.tolist() for b in straight]
    assert expected != [b.tolist() for b in loader()]  # epoch 2's order is not epoch 0's

    first = loader()
    first.sampler.set_epoch(2)
    it = iter(first)
    seen = [next(it).tolist(), next(it).tolist()]
    state = first.state_dict()

    resumed = loader()
    resumed.load_state_dict(state)
    it = iter(resumed)
    resumed.sampler.set_epoch(2)  # set after the iterator exists, as on resume
    assert seen + [b.tolist() for b in it] == expected
    assert sorted(torch.tensor(expected).flatten().tolist()) == list(range(10))
