"""UniDriveVLA's sparse perception front end (a Sparse4D-style unified decoder over the VLM's vision
features) and its checkpoint format, implemented natively in plain PyTorch (no mmcv, no compiled ops)."""

from vlga.upstream.unidrivevla.config import SparsePerceptionConfig
from vlga.upstream.unidrivevla.front_end import FrontEndState, SparseFrontEnd

__all__ = ["FrontEndState", "SparseFrontEnd", "SparsePerceptionConfig"]
