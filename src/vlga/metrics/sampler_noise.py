"""The planner's initial noise in evaluation, as a function of (evaluation seed, sample token, draw index).

The flow-matching planner integrates from ε ~ N(0, I); a fresh ``torch.randn`` per call makes the plan of a
sample depend on the batch order, on the protocol planned before it and on the checkpoint's RNG history, and
that noise moves UniAD L2 by about as much as the rows of an ablation differ. Drawn from the key instead, one
sample's ε is the same under both ego-status protocols, for every checkpoint and on every rank, so two
evaluations on the same samples differ only by their weights; draw ``k`` of ``vlga test --model.eval_draws K``
is the ε of key (seed, token, k).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import torch

from vlga.conventions.horizon import NUM_FUTURE_STEPS


def noise_key(seed: int, token: str, draw: int) -> int:
    """A 63-bit torch.Generator seed from (seed, token, draw): BLAKE2b of their text, so it does not depend on
    Python's per-process string hashing."""
    digest = hashlib.blake2b(f"{int(seed)}\x1f{token}\x1f{int(draw)}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & (2**63 - 1)


def keyed_noise(seed: int, tokens: Sequence[str], draw: int = 0, steps: int = NUM_FUTURE_STEPS) -> torch.Tensor:
    """(B, steps, 2) float32 N(0, I) on the CPU, row ``i`` drawn from :func:`noise_key` (seed, tokens[i], draw);
    the planner's ε in its normalised delta units (``batch["action_noise"]``)."""
    rows = [torch.randn(steps, 2, generator=torch.Generator().manual_seed(noise_key(seed, t, draw))) for t in tokens]
    if not rows:
        return torch.zeros(0, steps, 2)
    return torch.stack(rows)
