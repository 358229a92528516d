"""The past trajectory UniDriveVLA's nuScenes model reads (its ``hist_traj``), from the batch's.

The batch holds the LIDAR_TOP origin at -2.0, -1.5, -1.0, -0.5 s with a validity mask (docs/batch_format.md).
UniDriveVLA's history token and prompt read the origin at -1.5, -1.0, -0.5 and 0 s (the last always 0) with no
mask: its info converter (``tools/data_converter/vad_nuscenes_converter.py``, ``_fill_trainval_infos``) stores
per-step offsets over the 4 keyframes before the current one, a keyframe missing at a scene's start placed one
step before the next later keyframe (the step that keyframe takes to its own successor; the current one's is
to the next keyframe, 0 at a scene's end), and its loader (``LoadAnnotations3D_E2E`` with ``use_cumsum``)
sums them and subtracts the last sum. Converted UniDriveVLA weights need exactly that input.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

#: ``unidrivevla``: UniDriveVLA's ``hist_traj`` (:func:`unidrivevla_history`); ``batch``: ``ego_past_traj`` as
#: the batch holds it (what models trained from scratch on it, like the tiny demo, were trained on).
HISTORY_LAYOUTS = ("unidrivevla", "batch")


def check_history_layout(layout: str, key: str) -> None:
    """ValueError naming ``key`` unless ``layout`` is one of HISTORY_LAYOUTS."""
    if layout not in HISTORY_LAYOUTS:
        raise ValueError(f"{key}: expected one of {', '.join(HISTORY_LAYOUTS)}, got '{layout}'")


def unidrivevla_history(past: Tensor, past_mask: Tensor | None, next_position: Tensor | None) -> Tensor:
    """past (B, P, 2) m, the origin at -0.5 P ... -0.5 s; past_mask (B, P) bool (None: all valid);
    next_position (B, 2) m, the origin at +0.5 s, 0 where there is none (None: unknown, as 0)
    -> (B, P, 2) float32 m, the origin at -0.5 (P - 1) ... -0.5, 0 s. Frame: the current LIDAR_TOP (x right,
    y forward).

    A masked position is the next later position minus that one's step to its successor (0 -> +0.5 s for the
    current one): constant-velocity back-extrapolation, as UniDriveVLA's converter fills a scene's first
    keyframes. The earliest batch entry is not read: UniDriveVLA only uses it in an offset its loader drops.
    """
    b, p, _ = past.shape
    past = past.float()
    valid = (torch.ones(b, p, dtype=torch.bool, device=past.device) if past_mask is None
             else past_mask.bool())
    later = past.new_zeros(b, 2)  # the origin now
    step = past.new_zeros(b, 2) if next_position is None else next_position.float()
    out = [later]
    for i in range(p - 1, 0, -1):
        here = torch.where(valid[:, i, None], past[:, i], later - step)
        step = later - here
        later = here
        out.append(here)
    return torch.stack(out[::-1], dim=1)


def history_from_batch(batch: Mapping[str, Any], layout: str) -> Tensor:
    """A batch (docs/batch_format.md) -> (B, 4, 2) float32 m past waypoints in ``layout`` (HISTORY_LAYOUTS).

    ``unidrivevla`` takes the +0.5 s origin from ``ego_fut_traj`` / ``ego_fut_mask`` where the batch has them
    (dataset batches; UniDriveVLA's converter reads the next keyframe the same way) and as 0 where not (the
    closed-loop agent's, which has no future: its first tick has no past either, so all four entries are 0).
    """
    check_history_layout(layout, "history_layout")
    past = batch["ego_past_traj"].float()
    if layout == "batch":
        return past
    next_position = None
    if "ego_fut_traj" in batch and "ego_fut_mask" in batch:
        next_position = batch["ego_fut_traj"][:, 0].float() * batch["ego_fut_mask"][:, :1].float()
    return unidrivevla_history(past, batch.get("ego_past_mask"), next_position)
