"""Native Qwen3-VL (no transformers at run time): vision tower, on-device patchify, named sizes and checkpoint
reading. Its text decoder layers are the understanding expert's MoT layers (``vlga.experts.understanding``,
whose ``load_qwen3_vl`` builds the expert from a checkpoint); prompt and tokenizer live in ``vlga.text``."""

from vlga.upstream.qwen3_vl.config import Qwen3VLVisionConfig
from vlga.upstream.qwen3_vl.patchify import patchify
from vlga.upstream.qwen3_vl.presets import QWEN3_VL_PRESETS
from vlga.upstream.qwen3_vl.vision import Qwen3VLVisionTower

__all__ = ["Qwen3VLVisionConfig", "Qwen3VLVisionTower", "QWEN3_VL_PRESETS", "patchify"]
