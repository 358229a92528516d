"""What the closed-loop agent needs from the model, and the trained policy behind it."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import torch
from torch import Tensor

from vlga.checkpoints import load_policy
from vlga.conventions.ego_status import AGENT_SOURCES, PLANNER_SOURCES
from vlga.policy import VLGAPolicy

#: What ``plan`` takes: the agent's settings, or the planner's own sources as they are.
AGENT_EGO_SOURCES = {**AGENT_SOURCES, **{source: source for source in PLANNER_SOURCES}}


@runtime_checkable
class Planner(Protocol):
    """A trained policy seen from the agent.

    ``plan`` gets a batch exactly as a DataLoader yields it (docs/batch_format.md keys the agent can fill,
    uint8 ``images``, B = 1, already on the planner's device) and returns (B, 6, 2) ego waypoints at
    +0.5 ... +3.0 s: metres, current LIDAR frame, x right, y forward. ``ego_status_source`` is the agent
    config's value, passed through unchanged.
    """

    def plan(self, batch: dict[str, Tensor], ego_status_source: str) -> Tensor: ...


class CheckpointPlanner:
    """A trained policy behind the :class:`Planner` protocol. ``compile``: plan with the compiled prefix parts
    and sampling step (``VLGAPolicy.plan(compile=True)``; compiled over the first ticks, then reused whatever
    the prompt's length).
    ``times``: seconds per part of the plans so far (``VLGAPolicy.plan``'s ``times``: encode, mask, steps)."""

    def __init__(self, policy: VLGAPolicy, compile: bool = False):
        self.policy = policy.eval()
        self.processor = policy.processor()
        self.compile = compile
        self.times: dict[str, float] = {}
        self.sample_steps = getattr(policy.experts[policy.config.planner].config, "num_sample_steps", None)
        #: An expert reads the GT pointmap (an oracle: :attr:`vlga.experts.base.Expert.reads_gt_pointmap`).
        self.reads_gt_pointmap = any(expert.reads_gt_pointmap for expert in policy.experts.values())

    @torch.no_grad()
    def plan(self, batch: dict[str, Tensor], ego_status_source: str) -> Tensor:
        """uint8 (or [0, 1] float) images, B = 1 batches -> (B, 6, 2) waypoints, metres, LIDAR frame."""
        if ego_status_source not in AGENT_EGO_SOURCES:
            raise ValueError(f"ego_status_source: '{ego_status_source}' is not one of "
                             f"{', '.join(AGENT_EGO_SOURCES)}")
        images = batch["images"]
        if images.dtype == torch.uint8:
            batch = {**batch, "images": images.float().div(255.0)}
        source = AGENT_EGO_SOURCES[ego_status_source]
        return self.policy.plan(self.processor(batch), ego_status_source=source, compile=self.compile,
                                times=self.times, prefix_outputs=False,
                                split_attention=True)["trajectory"].float()


def load_planner(config_path: str | None, checkpoint: str, device: torch.device | str = "cpu",
                 quantize: str = "none", compile: bool = False) -> CheckpointPlanner:
    """A planner on ``device`` from a Lightning ``.ckpt`` (its own policy config; ``config_path`` may be None)
    or from an exported ``.safetensors`` plus the ``configs/model/*.yaml`` it was trained with; ``quantize``: the
    frozen experts' weights (:func:`vlga.checkpoints.load_policy`); ``compile``: the plan compiled."""
    return CheckpointPlanner(load_policy(checkpoint, config_path, quantize).to(device), compile)
