"""The seed of one training micro-batch: a hash of (run seed, rank, optimizer step, micro-batch).

Every data-parallel rank starts from the same run seed (``seed_everything``) and ``global_step`` advances once
per optimizer step, so the step alone would give all ranks and all accumulated micro-batches of an update the
same flow-matching noise, times and dropout masks. The tuple, hashed, gives each its own draw, and a run
resumed from a step-level checkpoint recomputes exactly the draws of the uninterrupted run. A hash rather than
a sum: ``seed + step + rank`` repeats across tuples (rank 1 of step 0 would draw rank 0's step 1).
"""

from __future__ import annotations

import hashlib
import struct


def micro_batch_seed(seed: int, rank: int, step: int, micro_batch: int) -> int:
    """seed: the run's seed (``torch.initial_seed()`` after ``seed_everything``, below 2**64); rank: the
    data-parallel rank; step: optimizer steps taken (``global_step``); micro_batch: position within the
    update's accumulated batches (0 .. accumulate_grad_batches - 1) -> a seed in [0, 2**64) for
    ``torch.manual_seed``: BLAKE2b of the four values, so nearby tuples give unrelated seeds."""
    if min(seed, rank, step, micro_batch) < 0:
        raise ValueError(f"micro_batch_seed: negative value in (seed {seed}, rank {rank}, step {step}, "
                         f"micro-batch {micro_batch})")
    digest = hashlib.blake2b(struct.pack("<4Q", seed, rank, step, micro_batch), digest_size=8,
                             person=b"vlga.train").digest()
    return int.from_bytes(digest, "little")
