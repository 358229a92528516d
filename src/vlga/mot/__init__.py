"""Generic Mixture-of-Transformers: per-expert weights coupled by one masked joint attention per layer.

It states what it needs from an expert (:class:`ExpertProtocol`) and imports no expert.
"""

from vlga.mot.assembler import CallPlan, KVPrefix, MoT, MoTConfig
from vlga.mot.mask import TokenMeta, VisibilityRules
from vlga.mot.protocol import ExpertProtocol, RotarySpec
from vlga.mot.stream import Stream

__all__ = ["CallPlan", "ExpertProtocol", "KVPrefix", "MoT", "MoTConfig", "RotarySpec", "Stream", "TokenMeta",
           "VisibilityRules"]
