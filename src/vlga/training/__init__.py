"""Lightning program of the paper's schedule: one module, its stage (what trains, on which losses) and EMA."""

from vlga.training.callbacks import EMA
from vlga.training.module import EMAConfig, OptimizerConfig, VLGAModule
from vlga.training.stage import Stage

__all__ = ["EMA", "EMAConfig", "OptimizerConfig", "Stage", "VLGAModule"]
