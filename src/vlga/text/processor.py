"""The data-side step that turns a batch's command and past trajectory into the understanding expert's tokens.

Building the prompt reads tensor values (command, waypoints) and runs a tokenizer, so it cannot happen inside
a traced or compiled forward; it runs where the batch is assembled (the DataModule's collate, the closed-loop
planner, ``example_batch``) and the model reads only fixed-shape tensors.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tokenizers import Tokenizer

from vlga.conventions.history import check_history_layout, history_from_batch
from vlga.text.prompt import DrivingPrompt
from vlga.text.rope_index import mrope_positions

#: Keys the processor adds; all batch-first.
PROMPT_KEYS = ("input_ids", "attention_mask", "visual_mask", "position_ids")


class PromptProcessor:
    """batch {images (B, V, 3, H, W), command (B,), ego_past_traj (B, 4, 2) m [, ego_past_mask, ego_fut_traj,
    ego_fut_mask]} -> the same batch plus
    input_ids (B, N) long, attention_mask (B, N) bool (prompt tokens, right padded), visual_mask (B, N) bool
    (image tokens) and position_ids (B, 3, N) long (M-RoPE t, h, w).

    ``factor``: image pixels per merged vision token along each side (patch size x spatial merge), so a view
    of H x W pixels has (H / factor) * (W / factor) image tokens. Only the images' shape is read.
    ``history_layout``: which past the prompt shows (vlga.conventions.history): ``unidrivevla``, UniDriveVLA's
    -1.5 ... 0 s (what its checkpoints were trained on), or ``batch``, ``ego_past_traj`` as it is.
    """

    def __init__(self, tokenizer: Tokenizer, view_tokens: Sequence[str], factor: int,
                 history_layout: str = "unidrivevla"):
        check_history_layout(history_layout, "history_layout")
        self.prompt = DrivingPrompt(tokenizer, view_tokens)
        self.factor = int(factor)
        self.history_layout = history_layout

    def grid(self, image_hw: Sequence[int]) -> tuple[int, int]:
        """(H, W) pixels -> (rows, cols) of merged vision tokens per view."""
        height, width = (int(s) for s in image_hw)
        if height % self.factor or width % self.factor:
            raise ValueError(f"images: {height}x{width} is not a multiple of {self.factor} on both sides; "
                             "resize before the model")
        return height // self.factor, width // self.factor

    def __call__(self, batch: Mapping[str, Any]) -> dict[str, Any]:
        rows, cols = self.grid(batch["images"].shape[-2:])
        commands = batch["command"].reshape(-1).tolist()
        pasts = history_from_batch(batch, self.history_layout).detach().cpu().tolist()
        prompts = [self.prompt(rows * cols, int(c), p) for c, p in zip(commands, pasts, strict=True)]
        b, length = len(prompts), max(len(p.ids) for p in prompts)
        ids = torch.full((b, length), self.prompt.pad_id, dtype=torch.long)
        visual = torch.zeros(b, length, dtype=torch.bool)
        valid = torch.zeros(b, length, dtype=torch.bool)
        positions = torch.zeros(b, 3, length, dtype=torch.long)
        for i, p in enumerate(prompts):
            n = len(p.ids)
            ids[i, :n] = torch.tensor(p.ids)
            visual[i, :n] = torch.tensor(p.is_image)
            valid[i, :n] = True
            positions[i, :, :n] = mrope_positions(p.is_image, (rows, cols))
        device = batch["command"].device
        added = {"input_ids": ids, "attention_mask": valid, "visual_mask": visual, "position_ids": positions}
        return {**batch, **{k: v.to(device) for k, v in added.items()}}
