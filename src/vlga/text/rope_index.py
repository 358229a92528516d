"""Interleaved M-RoPE position ids of one prompt, as Qwen3-VL assigns them to text and image tokens."""

from __future__ import annotations

import itertools

import torch
from torch import Tensor


def mrope_positions(is_image: list[bool], grid: tuple[int, int]) -> Tensor:
    """is_image (N,), grid (rows, cols) of merged tokens per image -> position ids (3, N) over (t, h, w).

    Text advances all three axes by one per token. Each image (a run of rows*cols image tokens) sits at one
    time step t = p and spans h = p + row, w = p + col from the current position p; the text after it
    resumes at p + max(rows, cols).
    """
    rows, cols = grid
    per_image = rows * cols
    r, c = torch.meshgrid(torch.arange(rows), torch.arange(cols), indexing="ij")
    image_offsets = torch.stack((torch.zeros(per_image, dtype=torch.long), r.flatten(), c.flatten()))
    chunks, position = [], 0
    for image, run in itertools.groupby(is_image):
        length = len(list(run))
        if not image:
            chunks.append(torch.arange(position, position + length).expand(3, -1))
            position += length
            continue
        if length % per_image:
            raise ValueError(f"prompt: a run of {length} image tokens is not a whole number of "
                             f"{per_image}-token images")
        for _ in range(length // per_image):
            chunks.append(image_offsets + position)
            position += max(rows, cols)
    if not chunks:
        return torch.zeros(3, 0, dtype=torch.long)
    return torch.cat(chunks, dim=1)
