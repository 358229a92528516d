"""Lightning program of the paper's schedule: one module, stage freezing and EMA as callbacks."""

from vlga.training.callbacks import EMA, StageFreezing
from vlga.training.module import OptimizerConfig, VLGAModule

__all__ = ["EMA", "StageFreezing", "OptimizerConfig", "VLGAModule"]
