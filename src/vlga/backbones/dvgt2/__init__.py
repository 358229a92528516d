"""DVGT-2 geometry backbone (frozen feature source of VLGA's geometry expert; registered as ``dvgt2``)."""

from vlga.backbones.dvgt2.config import DVGT2_PRESETS, DINOv3Config, DVGT2Config
from vlga.backbones.dvgt2.model import DVGT2, load_dvgt2

__all__ = ["DINOv3Config", "DVGT2", "DVGT2Config", "DVGT2_PRESETS", "load_dvgt2"]
