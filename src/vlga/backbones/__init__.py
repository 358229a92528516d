"""Frozen pretrained backbones, implemented natively and loaded from their published checkpoints."""

from vlga.backbones.dvgt2 import DVGT2, DVGT2Config, load_dvgt2
from vlga.backbones.qwen3_vl import QWEN3_VL_PRESETS, load_qwen3_vl

__all__ = ["DVGT2", "DVGT2Config", "load_dvgt2", "QWEN3_VL_PRESETS", "load_qwen3_vl"]
