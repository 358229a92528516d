"""Native Qwen3-VL (no transformers at run time): vision tower, prompt, tokenizers, checkpoint loading."""

from vlga.backbones.qwen3_vl.checkpoint import CheckpointError
from vlga.backbones.qwen3_vl.config import Qwen3VLVisionConfig
from vlga.backbones.qwen3_vl.loader import load_qwen3_vl
from vlga.backbones.qwen3_vl.patchify import patchify
from vlga.backbones.qwen3_vl.presets import QWEN3_VL_PRESETS
from vlga.backbones.qwen3_vl.tokenizer import demo_tokenizer
from vlga.backbones.qwen3_vl.vision import Qwen3VLVisionTower

__all__ = ["CheckpointError", "Qwen3VLVisionConfig", "Qwen3VLVisionTower", "QWEN3_VL_PRESETS",
           "demo_tokenizer", "load_qwen3_vl", "patchify"]
