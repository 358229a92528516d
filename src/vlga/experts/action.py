"""Action expert A: flow matching on normalised per-step waypoint deltas, conditioned as paper App. A.

A variant kept for the benchmark model; the paper's A, inherited from UniDriveVLA, is ``unidrivevla_action``
(vlga.experts.unidrivevla_action)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor, nn

from vlga.conventions.horizon import NUM_FUTURE_STEPS, NUM_PAST_STEPS
from vlga.experts.base import Expert, ExpertConfig, StepFn, Stream
from vlga.heads.conditioning import ActionConditioning
from vlga.heads.waypoints import deltas_to_waypoints, waypoints_to_deltas
from vlga.nn.flow_matching import euler_sample, masked_mse, training_point, velocity_target

EGO_STATUS_SOURCES = ("gt", "predicted")
X_T, T = "action_x_t", "action_t"  # batch overrides: (B, S, 2) normalised noisy deltas and (B,) flow time


def require(batch: Mapping[str, Any], keys: tuple[str, ...], why: str) -> None:
    missing = [k for k in keys if k not in batch]
    if missing:
        raise KeyError(f"action: {why} needs batch['{missing[0]}']")


@dataclass
class ActionConfig(ExpertConfig):
    """num_future_steps at 0.5 s; time_beta_*: t ~ Beta(alpha, beta), scaled to (t_min, 1);
    ego_status_source: "gt" (batch ego_velocity / ego_accel / command) or "predicted" (perception read-out);
    the expert's ego_status_source attribute starts from it and may be switched at evaluation."""

    sees: list[str] = field(default_factory=lambda: ["understanding", "perception", "geometry"])
    num_future_steps: int = NUM_FUTURE_STEPS
    num_past_steps: int = NUM_PAST_STEPS
    num_sample_steps: int = 10
    time_beta_alpha: float = 1.5
    time_beta_beta: float = 1.0
    t_min: float = 0.001
    time_min_period: float = 4e-3
    time_max_period: float = 4.0
    ego_status_source: str = "gt"


class ActionExpert(Expert):
    Config = ActionConfig
    loss_names = ("flow",)

    def __init__(self, config: ActionConfig):
        super().__init__(config)
        self._check_source(config.ego_status_source)
        self.ego_status_source = config.ego_status_source
        d = config.hidden_size
        self.in_proj = nn.Linear(2, d)
        self.step_embed = nn.Parameter(0.02 * torch.randn(config.num_future_steps, d))
        self.conditioning = ActionConditioning(
            d, config.num_past_steps, config.time_min_period, config.time_max_period
        )
        self.out_proj = nn.Linear(d, 2)
        # Identity until the data module provides dataset statistics.
        self.register_buffer("delta_mean", torch.zeros(2))
        self.register_buffer("delta_std", torch.ones(2))

    @staticmethod
    def _check_source(source: str) -> None:
        if source not in EGO_STATUS_SOURCES:
            raise ValueError(f"ego_status_source '{source}' is not one of {', '.join(EGO_STATUS_SOURCES)}")

    def set_action_stats(self, mean: Tensor, std: Tensor) -> None:
        """Per-axis mean / std (2,) m of the per-step waypoint deltas over the training set."""
        mean, std = torch.as_tensor(mean, dtype=torch.float32), torch.as_tensor(std, dtype=torch.float32)
        if mean.shape != (2,) or std.shape != (2,) or not bool((std > 0).all()):
            raise ValueError(f"action stats: mean and std must be (2,) with std > 0, got {mean} and {std}")
        self.delta_mean.copy_(mean)
        self.delta_std.copy_(std)

    def normalise(self, deltas_m: Tensor) -> Tensor:
        return (deltas_m - self.delta_mean) / self.delta_std

    def to_waypoints(self, x_norm: Tensor) -> Tensor:
        """Normalised deltas (B, S, 2) -> waypoints (B, S, 2) m, LIDAR_TOP, from the origin."""
        return deltas_to_waypoints(x_norm * self.delta_std + self.delta_mean)

    def ego_status(
        self,
        batch: Mapping[str, Any],
        upstream: Mapping[str, Mapping[str, Tensor]],
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(velocity (B, 2) m/s, accel (B, 2) m/s², command (B,)) from the GT batch or from perception."""
        self._check_source(self.ego_status_source)
        if self.ego_status_source == "gt":
            require(batch, ("ego_velocity", "ego_accel", "command"), "ego_status_source 'gt'")
            return batch["ego_velocity"], batch["ego_accel"], batch["command"]
        pred = upstream.get("perception", {})
        missing = [k for k in ("ego_velocity", "ego_accel", "ego_command_logits") if k not in pred]
        if missing:
            raise KeyError(
                f"action: ego_status_source 'predicted' needs upstream['perception']['{missing[0]}']"
            )
        return pred["ego_velocity"], pred["ego_accel"], pred["ego_command_logits"].argmax(-1)

    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        """Inference (batch has action_x_t / action_t) embeds them; training samples ε, t, keeps ε, a, t."""
        extras: dict[str, Any] = {}
        if X_T in batch:
            x_t, t = batch[X_T], batch[T]
        else:
            require(batch, ("ego_fut_traj",), "training (a batch without action_x_t)")
            actions = self.normalise(waypoints_to_deltas(batch["ego_fut_traj"].float()))
            c = self.config
            noise, t, x_t = training_point(actions, c.time_beta_alpha, c.time_beta_beta, c.t_min)
            extras = {"noise": noise, "actions": actions, "t": t}
        velocity, accel, command = self.ego_status(batch, upstream)
        require(batch, ("ego_past_traj",), "the past-trajectory conditioning")
        past = batch["ego_past_traj"]
        past_mask = batch.get(
            "ego_past_mask", torch.ones(past.shape[:2], dtype=torch.bool, device=past.device)
        )
        cond = self.conditioning(velocity.float(), accel.float(), command, past.float(), past_mask, t.float())
        tokens = self.in_proj(x_t.float()) + self.step_embed + cond[:, None]
        valid = torch.ones(tokens.shape[:2], dtype=torch.bool, device=tokens.device)
        return Stream(tokens, valid, extras=extras)

    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """hidden (B, S, D) -> velocity (B, S, 2): the flow field dx_t/dt in normalised delta units."""
        return {"velocity": self.out_proj(hidden)}

    def loss(
        self, outputs: Mapping[str, Tensor], stream: Stream, batch: Mapping[str, Any]
    ) -> dict[str, Tensor]:
        if "noise" not in stream.extras:
            raise ValueError("action: the flow loss needs a training embed (batch without action_x_t)")
        require(batch, ("ego_fut_mask",), "the flow loss")
        target = velocity_target(stream.extras["actions"], stream.extras["noise"])
        return {"flow": masked_mse(outputs["velocity"], target, batch["ego_fut_mask"].bool())}

    def generate(
        self,
        step: StepFn,
        batch: Mapping[str, Any],
        upstream: Mapping[str, Mapping[str, Tensor]],
    ) -> dict[str, Tensor]:
        """Euler-integrate from ε (batch["action_noise"] if given, else N(0, I)) at t = 1 to t = 0 ->
        trajectory (B, S, 2) m, LIDAR_TOP, at 0.5 s steps."""
        noise = batch.get("action_noise")
        if noise is None:
            b = batch["ego_past_traj"].shape[0]
            noise = torch.randn(b, self.config.num_future_steps, 2, device=self.delta_mean.device)
        x_0 = euler_sample(lambda x, t: step({X_T: x, T: t})["velocity"], noise, self.config.num_sample_steps)
        return {"trajectory": self.to_waypoints(x_0)}

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        """Straight-ahead driving at about 5 m/s with the last future step missing."""
        b, s = batch_size, self.config.num_future_steps
        times_s = 0.5 * torch.arange(1, s + 1, dtype=torch.float32)
        fut = torch.stack([0.1 * torch.randn(b, s, generator=generator), 5.0 * times_s.expand(b, s)], dim=-1)
        past_s = -0.5 * torch.arange(self.config.num_past_steps, 0, -1, dtype=torch.float32)
        past = torch.stack([torch.zeros(b, past_s.numel()), 5.0 * past_s.expand(b, -1)], dim=-1)
        fut_mask = torch.ones(b, s, dtype=torch.bool)
        fut_mask[:, -1] = False
        return {
            "ego_fut_traj": fut,
            "ego_fut_mask": fut_mask,
            "ego_past_traj": past,
            "ego_past_mask": torch.ones(b, past_s.numel(), dtype=torch.bool),
            "ego_velocity": torch.tensor([0.0, 5.0]).expand(b, 2).clone(),
            "ego_accel": 0.1 * torch.randn(b, 2, generator=generator),
            "command": torch.full((b,), 2, dtype=torch.long),
        }
