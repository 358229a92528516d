"""``load_qwen3_vl``: a Hugging Face Qwen3-VL checkpoint directory -> a ready U expert."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from vlga.backbones.qwen3_vl.checkpoint import CheckpointError, expert_fields
from vlga.config import from_dict

if TYPE_CHECKING:
    from vlga.experts.understanding import UnderstandingExpert

__all__ = ["CheckpointError", "load_qwen3_vl"]


def load_qwen3_vl(checkpoint_dir: str | Path, **overrides: Any) -> UnderstandingExpert:
    """Build the expert the checkpoint describes and load it strictly; ``overrides`` set other config fields
    (e.g. compute_logits=True, tokenizer=...; vision={...} merges into the vision block). Parameters keep the
    stored dtype (bfloat16 for the published weights) and live on the CPU."""
    # Imported here: the expert module imports this package, which re-exports this function.
    from vlga.experts.understanding import UnderstandingExpert

    fields = expert_fields(checkpoint_dir)
    vision = {**fields.pop("vision"), **overrides.pop("vision", {})}
    data = {**fields, **overrides, "vision": vision, "checkpoint": str(checkpoint_dir)}
    config = from_dict(UnderstandingExpert.Config, data, "qwen3_vl")
    return UnderstandingExpert(config)
