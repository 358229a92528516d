"""Generic Mixture-of-Transformers: per-expert weights coupled by one masked joint attention per layer."""

from vlga.mot.assembler import MoT, MoTConfig, KVPrefix
from vlga.mot.mask import TokenMeta, VisibilityRules

__all__ = ["MoT", "MoTConfig", "KVPrefix", "TokenMeta", "VisibilityRules"]
