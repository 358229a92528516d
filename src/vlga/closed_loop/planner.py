"""What the closed-loop agent needs from the model: one call from a batch to a trajectory."""

from __future__ import annotations

import importlib
from typing import Protocol, runtime_checkable

from torch import Tensor


@runtime_checkable
class Planner(Protocol):
    """A trained policy seen from the agent.

    ``plan`` gets a batch exactly as a DataLoader yields it (docs/batch_format.md keys the agent can fill,
    uint8 ``images``, B = 1, already on the planner's device) and returns (B, 6, 2) ego waypoints at
    +0.5 ... +3.0 s: metres, current LIDAR frame, x right, y forward. ``ego_status_source`` is the agent
    config's value, passed through unchanged.
    """

    def plan(self, batch: dict[str, Tensor], ego_status_source: str) -> Tensor: ...


def load_planner(config_path: str, checkpoint: str) -> Planner:
    """``vlga.policy.load_planner``, imported only when an agent starts (it pulls in the whole model)."""
    try:
        policy = importlib.import_module("vlga.policy")
    except ImportError as exc:
        raise RuntimeError("the closed-loop agent needs vlga.policy.load_planner, which is not importable "
                           f"({exc})") from None
    planner = policy.load_planner(config_path, checkpoint)
    if not isinstance(planner, Planner):
        raise TypeError(f"vlga.policy.load_planner returned {type(planner).__name__}, which has no "
                        "plan(batch, ego_status_source) method")
    return planner
