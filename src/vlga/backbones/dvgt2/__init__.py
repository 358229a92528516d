"""DVGT-2 geometry backbone (frozen feature source of VLGA's geometry expert)."""

from vlga.backbones.dvgt2.config import DINOv3Config, DVGT2Config
from vlga.backbones.dvgt2.loader import CheckpointError, load_dvgt2
from vlga.backbones.dvgt2.model import DVGT2

__all__ = ["CheckpointError", "DINOv3Config", "DVGT2", "DVGT2Config", "load_dvgt2"]
