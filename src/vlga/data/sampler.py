"""Shuffling that depends only on (seed, epoch), so a run resumed from a checkpoint sees the same order."""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """A permutation of range(n) drawn from a generator seeded with ``seed + epoch``; Lightning calls
    :meth:`set_epoch` each epoch (and wraps this sampler for DDP ranks).

    Stateful (``state_dict``: the epoch and how many indices it has handed out), so a stateful loader's
    checkpoint resumes it mid-epoch in the right epoch's order, however late the epoch is set on resume.
    """

    def __init__(self, num_samples: int, seed: int = 0):
        self.num_samples = num_samples
        self.seed = seed
        self.epoch = 0
        self._yielded = 0
        self._resume_at = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed + self.epoch)
        order = torch.randperm(self.num_samples, generator=g).tolist()
        start, self._resume_at = self._resume_at, 0
        self._yielded = start
        for index in order[start:]:
            self._yielded += 1
            yield index

    def __len__(self) -> int:
        return self.num_samples

    def state_dict(self) -> dict[str, int]:
        return {"epoch": self.epoch, "yielded": self._yielded}

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.epoch, self._resume_at = int(state["epoch"]), int(state["yielded"])
