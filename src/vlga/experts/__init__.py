"""Experts of the MoT and the registry they resolve through.

Built-ins (understanding, perception, geometry, action) register through the same ``vlga.experts``
entry-point group as third-party experts; importing this package imports none of them.
"""

from vlga.experts.base import Expert, ExpertConfig, Stream
from vlga.experts.registry import ExpertRegistryError, available, build, get, register, unregister

__all__ = ["Expert", "ExpertConfig", "Stream", "ExpertRegistryError", "available", "build", "get", "register",
           "unregister"]
