"""Action expert A as UniDriveVLA builds it (the paper's A, inherited and unfrozen in the joint stage).

This is VLGA's only A. Paper App. A describes its conditioning (ego status, past trajectory, flow time) as
projections summed into the action tokens; the paper's A is inherited from UniDriveVLA, weights included, and
those weights embed the same inputs as separate status / history tokens with concat-fused time, so vlga builds
that layout and carries no summed variant (it could load none of the inherited weights).

Tokens [history], status, 6 actions (``QwenVL3APlanningHead.embed_suffix``): the status token embeds the
one-hot command and the 6-d ego status (GT, or P's prediction in the without-ego-status protocol); each action
token fuses its noisy normalised delta with the flow time by concat + MLP. Visibility inside the stream follows
UniDriveVLA's inference mask: the history token sees itself, the others see the whole stream (block-causal
segments 0 | 1 1 …). The history token reads ``hist_traj`` (B, 4, 2), which this expert's data-side step
adds (UniDriveVLA's past at -1.5 … 0 s for converted weights, vlga.conventions.history). Targets are
per-step deltas normalised with fixed statistics (nuScenes: μ = [0.0233, 2.2707], σ = [0.3427, 1.8668] m); the
loss is Min-SNR(γ = 5)-weighted flow matching + 0.5 × waypoint MSE.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from vlga import weights
from vlga.conventions.ego_status import (
    PLANNER_SOURCES,
    STATUS_DIMS,
    check_layout,
    ego_status_from_batch,
    example_status_inputs,
)
from vlga.conventions.history import check_history_layout, history_from_batch
from vlga.conventions.horizon import NUM_COMMANDS, NUM_FUTURE_STEPS, NUM_PAST_STEPS
from vlga.experts.base import Expert, ExpertConfig, StepFn, Stream
from vlga.heads.min_snr_flow import min_snr_flow_loss
from vlga.heads.unidrivevla_conditioning import ActionTokens
from vlga.heads.waypoints import waypoints_to_deltas
from vlga.nn.flow_matching import euler_sample, training_point

X_T, T = "action_x_t", "action_t"  # batch overrides: (B, S, 2) normalised noisy deltas and (B,) flow time


def require(batch: Mapping[str, Any], keys: tuple[str, ...], why: str) -> None:
    missing = [k for k in keys if k not in batch]
    if missing:
        raise KeyError(f"action: {why} needs batch['{missing[0]}']")


def check_source(source: str) -> None:
    if source not in PLANNER_SOURCES:
        raise ValueError(f"ego_status_source '{source}' is not one of {', '.join(PLANNER_SOURCES)}")


@dataclass(frozen=True)
class HistoryStep:
    """The data-side step: batch -> the same batch plus ``hist_traj`` (B, 4, 2) m, the past in ``layout``."""

    layout: str

    def __call__(self, batch: Mapping[str, Any]) -> dict[str, Any]:
        return {**batch, "hist_traj": history_from_batch(batch, self.layout)}


@dataclass
class ActionConfig(ExpertConfig):
    """num_future_steps / num_past_steps at 0.5 s; num_sample_steps: Euler steps of generate. time_beta_*: the
    training flow time t ~ Beta(alpha, beta), scaled to (t_min, 1); time_*_period: the sin/cos time embedding's
    periods. history_token: a token for the past waypoints (nuScenes model; its Bench2Drive model has none).
    history_layout: the past it reads (vlga.conventions.history): ``unidrivevla``, UniDriveVLA's -1.5 … 0 s,
    which its weights were trained on; ``batch``, ``ego_past_traj`` as it is (the tiny demo's).
    command_key / num_commands: the batch key of the navigation command and its classes (3; Bench2Drive: 6,
    ``command_b2d``). delta_mean / delta_std: fixed normalisation of the per-step deltas, metres (Bench2Drive:
    [-0.0222, 2.0249] / [0.6720, 1.8586]). min_snr_gamma, waypoint_loss_weight, waypoint_grad_window: the loss.
    ego_status_source: "gt" (from the batch, vlga.conventions.ego_status) or "predicted" (the
    ``perception_source`` expert's ``ego_status`` read-out); the expert's ego_status_source attribute starts as
    this and may be switched at evaluation. status_layout: which release's status values the GT status holds,
    ``nuscenes`` or ``bench2drive`` (vlga.conventions.ego_status); status_dims: how many (6;
    ``nuscenes`` takes up to 9, the converter's leading entries: 7-9 are the ego velocity).
    checkpoint: this expert's weights (vlga layout, from ``vlga convert-unidrivevla``), loaded strictly at
    build time; they train in the joint stage."""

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
    pattern: str = "block_causal"
    history_token: bool = True
    history_layout: str = "unidrivevla"
    command_key: str = "command"
    num_commands: int = NUM_COMMANDS
    status_dims: int = STATUS_DIMS
    delta_mean: list[float] = field(default_factory=lambda: [0.0233, 2.2707])
    delta_std: list[float] = field(default_factory=lambda: [0.3427, 1.8668])
    min_snr_gamma: float = 5.0
    waypoint_loss_weight: float = 0.5
    waypoint_grad_window: int = 3
    perception_source: str = "perception"
    status_layout: str = "nuscenes"
    checkpoint: str | None = None


class ActionExpert(Expert):
    Config = ActionConfig
    loss_names = ("flow",)

    def __init__(self, config: ActionConfig):
        if config.pattern != "block_causal":
            raise ValueError("action: UniDriveVLA's action stream is block_causal (history | status + actions)")
        check_layout(config.status_layout, "action.status_layout", config.status_dims, "action.status_dims")
        check_history_layout(config.history_layout, "action.history_layout")
        super().__init__(config)
        if config.history_token:
            self.processor = HistoryStep(config.history_layout)
        self.ego_status_source = config.ego_status_source
        self._check_source(self.ego_status_source)
        history = 2 * config.num_past_steps if config.history_token else None
        self.tokens = ActionTokens(config.hidden_size, config.num_commands + config.status_dims, history,
                                   config.time_min_period, config.time_max_period)
        self.action_out_proj = nn.Linear(config.hidden_size, 2)
        # UniDriveVLA adds 1e-6 to σ wherever it (de)normalises.
        self.register_buffer("delta_mean", torch.tensor(config.delta_mean), persistent=False)
        self.register_buffer("delta_std", torch.tensor(config.delta_std) + 1e-6, persistent=False)
        if config.checkpoint:
            weights.load(self, weights.read_file(config.checkpoint), f"action.checkpoint {config.checkpoint}")

    def external_weights(self) -> dict[str, str]:
        return {"": self.config.checkpoint} if self.config.checkpoint else {}

    _check_source = staticmethod(check_source)

    def normalise(self, deltas_m: Tensor) -> Tensor:
        return (deltas_m - self.delta_mean) / self.delta_std

    def to_waypoints(self, x_norm: Tensor) -> Tensor:
        """Normalised deltas (B, S, 2) -> waypoints (B, S, 2) m, LIDAR_TOP, from the origin."""
        return (x_norm * self.delta_std + self.delta_mean).cumsum(dim=1)

    def status(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Tensor:
        """(B, num_commands + status_dims): one-hot command ⊕ ego status (GT or P's prediction)."""
        self._check_source(self.ego_status_source)
        c = self.config
        require(batch, (c.command_key,), "the status token")
        if self.ego_status_source == "gt":
            ego = ego_status_from_batch(batch, c.status_layout, c.status_dims)
        else:
            pred = upstream.get(c.perception_source, {})
            if "ego_status" not in pred:
                raise KeyError(f"action: ego_status_source 'predicted' needs upstream['{c.perception_source}']"
                               "['ego_status']")
            ego = pred["ego_status"].float()
            if ego.shape[-1] != c.status_dims:
                raise ValueError(f"action: status_dims is {c.status_dims} but {c.perception_source}'s ego_status "
                                 f"read-out has {ego.shape[-1]} (set its front_end.status_dims to match)")
        command = F.one_hot(batch[c.command_key].long(), c.num_commands).to(ego.dtype)
        return torch.cat([command, ego], dim=-1)

    def upstream_reads(self) -> tuple[str, ...]:
        """P's read-out while the status token takes its predicted ego status; no read-out otherwise."""
        return (self.config.perception_source,) if self.ego_status_source == "predicted" else ()

    def embed(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]]) -> Stream:
        """Inference (batch has action_x_t / action_t) embeds them; training samples ε, t and keeps ε, a, x_t, t."""
        c, extras = self.config, {}
        if X_T in batch:
            x_t, t = batch[X_T], batch[T]
        else:
            require(batch, ("ego_fut_traj",), "training (a batch without action_x_t)")
            actions = self.normalise(waypoints_to_deltas(batch["ego_fut_traj"].float()))
            noise, t, x_t = training_point(actions, c.time_beta_alpha, c.time_beta_beta, c.t_min)
            extras = {"noise": noise, "actions": actions, "x_t": x_t, "t": t}
        tokens = self.tokens(x_t.float(), t.float(), self.status(batch, upstream), self._history(batch))
        valid, segment = self._stream_meta(tokens.shape[0], tokens.device)
        return Stream(tokens, valid, segment=segment, extras=extras)

    def condition(self, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]],
                  ) -> dict[str, Tensor]:
        """The status and history tokens, the time embedding's frequencies and the stream's metadata."""
        tokens = self.tokens.condition_tokens(self.status(batch, upstream), self._history(batch))
        valid, segment = self._stream_meta(tokens.shape[0], tokens.device)
        return {"tokens": tokens, "frequencies": self.tokens.time_frequencies(tokens.device), "valid": valid,
                "segment": segment}

    def embed_step(self, conditioning: Mapping[str, Tensor], batch: Mapping[str, Any]) -> Stream:
        """The action tokens of batch's action_x_t / action_t after the conditioning tokens."""
        actions = self.tokens.action_tokens(batch[X_T].float(), batch[T].float(), conditioning["frequencies"])
        tokens = torch.cat([conditioning["tokens"], actions], dim=1)
        return Stream(tokens, conditioning["valid"], segment=conditioning["segment"])

    def _history(self, batch: Mapping[str, Any]) -> Tensor | None:
        if not self.config.history_token:
            return None
        require(batch, ("hist_traj",), "the history token (the policy's processor adds it)")
        return batch["hist_traj"].float().flatten(1)

    def _stream_meta(self, batch_size: int, device: torch.device) -> tuple[Tensor, Tensor]:
        """valid, segment (B, S_cond + S): no padding; the history token in segment 0, the rest in 1."""
        n = self.tokens.num_condition_tokens + self.config.num_future_steps
        segment = torch.ones(batch_size, n, dtype=torch.long, device=device)
        segment[:, 0] = 0 if self.config.history_token else 1
        return torch.ones(batch_size, n, dtype=torch.bool, device=device), segment

    def read(self, hidden: Tensor, stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """hidden (B, S_cond + S, D) -> velocity (B, S, 2): dx_t/dt in normalised delta units."""
        return {"velocity": self.action_out_proj(hidden[:, -self.config.num_future_steps:])}

    def loss(self, outputs: Mapping[str, Tensor], stream: Stream, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        if "noise" not in stream.extras:
            raise ValueError("action: the flow loss needs a training embed (batch without action_x_t)")
        require(batch, ("ego_fut_mask",), "the flow loss")
        e, c = stream.extras, self.config
        return {"flow": min_snr_flow_loss(outputs["velocity"], e["x_t"], e["t"], e["noise"], e["actions"],
                                          batch["ego_fut_mask"].bool(), self.delta_mean, self.delta_std,
                                          c.min_snr_gamma, c.waypoint_loss_weight, c.waypoint_grad_window)}

    def generate(self, step: StepFn, batch: Mapping[str, Any], upstream: Mapping[str, Mapping[str, Tensor]],
                 ) -> dict[str, Tensor]:
        """Euler-integrate from ε (batch["action_noise"] if given, else N(0, I)) at t = 1 to t = 0 ->
        trajectory (B, S, 2) m, LIDAR_TOP, at 0.5 s steps."""
        noise = batch.get("action_noise")
        if noise is None:
            b = batch[self.config.command_key].shape[0]
            noise = torch.randn(b, self.config.num_future_steps, 2, device=self.delta_mean.device)
        x_0 = euler_sample(lambda x, t: step({X_T: x, T: t})["velocity"], noise, self.config.num_sample_steps)
        return {"trajectory": self.to_waypoints(x_0)}

    def example_batch(self, batch_size: int, generator: torch.Generator) -> dict[str, Any]:
        """Straight-ahead driving at about 5 m/s with the last future step missing."""
        b, s, c = batch_size, self.config.num_future_steps, self.config
        times_s = 0.5 * torch.arange(1, s + 1, dtype=torch.float32)
        fut = torch.stack([0.1 * torch.randn(b, s, generator=generator), 5.0 * times_s.expand(b, s)], dim=-1)
        past_s = -0.5 * torch.arange(c.num_past_steps, 0, -1, dtype=torch.float32)
        past = torch.stack([torch.zeros(b, past_s.numel()), 5.0 * past_s.expand(b, -1)], dim=-1)
        fut_mask = torch.ones(b, s, dtype=torch.bool)
        fut_mask[:, -1] = False
        batch = {
            "ego_fut_traj": fut, "ego_fut_mask": fut_mask, "ego_past_traj": past,
            "ego_accel": 0.1 * torch.randn(b, 2, generator=generator),
            "ego_yaw_rate": 0.01 * torch.randn(b, generator=generator),
            c.command_key: torch.randint(0, c.num_commands, (b,), generator=generator),
            **example_status_inputs(b, generator, c.status_layout, c.status_dims),
        }
        return self.processor(batch) if self.processor is not None else batch
