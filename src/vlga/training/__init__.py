"""Lightning program of the paper's schedule: one module, its stage (what trains, on which losses) and EMA.

Names resolve on first use, so ``vlga.training.stage`` imports without Lightning (15 s to import).
"""

from importlib import import_module

_HOME = {"EMA": "vlga.training.callbacks", "EMAConfig": "vlga.training.module",
         "OptimizerConfig": "vlga.training.module", "Stage": "vlga.training.stage",
         "VLGAModule": "vlga.training.module"}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module 'vlga.training' has no attribute '{name}'")
    return getattr(import_module(_HOME[name]), name)
