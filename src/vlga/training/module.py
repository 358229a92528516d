"""The one LightningModule: the assembled policy, the stage's loss weights, evaluation under both protocols."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import torch
from torch.distributed.fsdp import FSDPModule

from vlga import weights
from vlga.atomic import atomic_write_bytes
from vlga.checkpoints import CheckpointError, external_prefixes, load_weights
from vlga.config import from_dict
from vlga.conventions.ego_status import PLANNER_SOURCES
from vlga.metrics.baselines import constant_velocity_baseline
from vlga.metrics.sampler_noise import keyed_noise
from vlga.policy import PolicyConfig, VLGAPolicy
from vlga.quantization import check_mode, quantize_frozen
from vlga.sharding import shard_policy
from vlga.training.callbacks import EMA
from vlga.training.checkpointing import counted_steps
from vlga.training.optim import OptimizerConfig, build_optimizer
from vlga.training.seeding import micro_batch_seed
from vlga.training.stage import Stage
from vlga.weights import TensorInfo


@dataclass
class EMAConfig:
    """Exponential moving average of the trainable weights (paper App. B: 2e-4, 2,000 warm-up steps)."""

    momentum: float = 2e-4
    warmup_steps: int = 2000


class VLGAModule(pl.LightningModule):
    """policy: the expert table (``configs/model/*.yaml``); stage: the stage's loss weights and trainable
    patterns, checked together at start-up (:class:`Stage`); ema: the averaged weights evaluation and export
    use; init_from: weights to start from (a ``.ckpt``, an exported ``.safetensors`` or a run directory,
    whose latest ``last.ckpt`` is used); init_strict: False allows keys missing from / unknown to init_from
    (e.g. a geometry stage starting from a baseline run that had no G), never mis-shaped ones;
    drop_experts: experts of ``policy`` this run leaves out (ablations, e.g. no G); eval_ego_sources:
    ego-status protocols of ``vlga test``; eval_draws: plans per sample in ``vlga test`` (reported: their mean and
    the std over draws; 1, as UniDriveVLA samples); eval_seed: the key of the planner's initial noise in
    ``vlga test`` and ``vlga predict`` (:mod:`vlga.metrics.sampler_noise`: a sample's noise is the same under
    both protocols and for every checkpoint); eval_quantize: ``vlga test`` / ``predict`` run the frozen experts
    quantized (none | int8 | int8_dynamic | fp8; :mod:`vlga.quantization`), from the checkpoint's float weights."""

    def __init__(self, policy: PolicyConfig, stage: Stage, optimizer: OptimizerConfig | None = None,
                 ema: EMAConfig | None = None, init_from: str | None = None, init_strict: bool = True,
                 drop_experts: list[str] | None = None, eval_ego_sources: list[str] | None = None,
                 report_dir: str | None = None, eval_draws: int = 1, eval_seed: int = 0,
                 eval_quantize: str = "none"):
        super().__init__()
        optimizer = optimizer or OptimizerConfig()
        ema = ema or EMAConfig()
        policy = policy if isinstance(policy, PolicyConfig) else from_dict(PolicyConfig, policy, "model.policy")
        stage = stage if isinstance(stage, Stage) else from_dict(Stage, stage, "model.stage")
        self.save_hyperparameters({
            "policy": _plain(policy), "stage": _plain(stage), "optimizer": _plain(optimizer), "ema": _plain(ema),
            "init_from": init_from, "init_strict": init_strict, "drop_experts": list(drop_experts or []),
            "eval_ego_sources": eval_ego_sources, "report_dir": report_dir, "eval_draws": eval_draws,
            "eval_seed": eval_seed, "eval_quantize": eval_quantize})
        self.policy = VLGAPolicy(policy, drop=drop_experts or ())
        self.stage = stage
        stage.apply(self.policy)
        self.optimizer_config = optimizer
        self.ema = EMA(ema.momentum, ema.warmup_steps)
        self.eval_ego_sources = list(eval_ego_sources or PLANNER_SOURCES)
        for source in self.eval_ego_sources:
            if source not in PLANNER_SOURCES:
                raise ValueError(f"model.eval_ego_sources: unknown '{source}' (choose from {', '.join(PLANNER_SOURCES)})")
        if eval_draws < 1:
            raise ValueError(f"model.eval_draws: must be at least 1, got {eval_draws}")
        self.eval_draws, self.eval_seed = eval_draws, eval_seed
        self.report_dir = report_dir
        self.eval_quantize = check_mode(eval_quantize, "model.eval_quantize")
        self.loaded_ema: dict[str, torch.Tensor] | None = None
        self._evaluation = None
        self._predictions: list[dict[str, Any]] = []
        self.init_from, self.init_strict = init_from, init_strict
        self._base_seed = torch.initial_seed()
        self._gradients_checked = False

    def configure_model(self) -> None:
        """Under a sharded strategy (ModelParallelStrategy: it sets the device mesh) the FSDP2 plan of
        :mod:`vlga.sharding` over the data-parallel devices; nothing otherwise."""
        if self._device_mesh is not None and not isinstance(self.policy, FSDPModule):
            shard_policy(self.policy, self._device_mesh["data_parallel"])

    def configure_callbacks(self) -> list[pl.Callback]:
        """The callbacks every stage shares; one instance per module, so fit, test and resume share its state."""
        return [self.ema]

    # --- what a fit starts from ------------------------------------------------------------------------
    def setup(self, stage: str) -> None:
        # init_from seeds a *new* fit; evaluation and resumed fits restore their own checkpoint instead.
        resuming = self._trainer is not None and self.trainer.ckpt_path is not None
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        self.prepare(dm, load_init=stage == "fit" and not resuming)

    def prepare(self, datamodule: Any = None, load_init: bool = True) -> None:
        """What a fit starts from: ``init_from``'s weights (when ``load_init``), and ``datamodule`` handed
        this policy's batch processor."""
        if load_init and self.init_from:
            load_weights(self.policy, self.init_from, strict=self.init_strict)
        if datamodule is not None and hasattr(datamodule, "processor"):  # batches leave the loaders as input
            datamodule.processor = self.policy.processor()

    # --- training -----------------------------------------------------------------------------------
    def on_fit_start(self) -> None:
        self._base_seed = torch.initial_seed()  # what seed_everything set, before any step reseeds
        self._gradients_checked = False
        # Lightning keeps the modes modules have (and restores them around validation): set the stage's here,
        # frozen experts in eval mode (VLGAPolicy.train).
        self.policy.train()

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> torch.Tensor:
        # A micro-batch's randomness (flow-matching noise and times, dropout) is a function of (seed, rank,
        # step, micro-batch): no two ranks or accumulated micro-batches of an update share it, and a run resumed
        # from a step-level checkpoint draws what the uninterrupted run drew. batch_idx counts the epoch's
        # batches as Lightning's accumulation does (an update ends where (batch_idx + 1) % k == 0).
        micro_batch = batch_idx % self.trainer.accumulate_grad_batches
        torch.manual_seed(micro_batch_seed(self._base_seed, self.global_rank, self.global_step, micro_batch))
        total, parts = self.policy(batch, self.stage.active)
        _check_finite(total, parts, self.global_step)
        bs = batch["images"].shape[0]
        self.log("train/loss", total, prog_bar=True, batch_size=bs)
        for k, v in parts.items():
            self.log(f"train/{k}", v, batch_size=bs)
        return total

    def on_after_backward(self) -> None:
        # The fit's first backward shows what the stage's losses reach on real data, before any update and
        # before DDP's next step would stop on a parameter that got no gradient.
        if not self._gradients_checked:
            self._gradients_checked = True
            self.stage.check_reached(self.policy)

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        total, parts = self.policy(batch, self.stage.active)
        bs = batch["images"].shape[0]
        self.log("val/loss", total, prog_bar=True, batch_size=bs, sync_dist=True)
        for k, v in parts.items():
            self.log(f"val/{k}", v, batch_size=bs, sync_dist=True)

    def configure_optimizers(self):
        total = counted_steps(self.trainer) if self._trainer is not None else 1
        return build_optimizer(self, self.optimizer_config, total)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Leave out frozen parts that their experts reload from their own files (the VLM, DVGT-2, P)."""
        external = {f"policy.{k}": v for k, v in external_prefixes(self.policy, frozen_only=True).items()}
        if external:
            prefixes = tuple(external)
            checkpoint["state_dict"] = {k: v for k, v in checkpoint["state_dict"].items()
                                        if not k.startswith(prefixes)}
            checkpoint["vlga_external"] = external

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        self.loaded_ema = checkpoint.get("vlga_ema")
        recorded = checkpoint.get("vlga_external", {})
        current = {f"policy.{k}": v for k, v in external_prefixes(self.policy).items()}
        for prefix, source in recorded.items():
            if current.get(prefix) != source:
                raise CheckpointError(f"checkpoint left '{prefix}' to be loaded from {source}, but this model's "
                                      f"config loads it from {current.get(prefix)}; use the run's own config")
        own = self.state_dict()
        if recorded:  # those tensors were loaded from their files when the experts were built
            prefixes = tuple(recorded)
            checkpoint["state_dict"].update({k: v for k, v in own.items() if k.startswith(prefixes)})
        # Names, shapes and dtype kinds checked as every weights file is, before Lightning copies anything.
        where = str(self.trainer.ckpt_path) if self._trainer is not None and self.trainer.ckpt_path else "checkpoint"
        weights.check({k: TensorInfo.of(v) for k, v in checkpoint["state_dict"].items()},
                      {k: TensorInfo.of(v) for k, v in own.items()}, where)

    # --- evaluation -----------------------------------------------------------------------------------
    def plan(self, batch: dict[str, Any], ego_status_source: str = "gt", draw: int = 0) -> torch.Tensor:
        """(B, 6, 2) planned waypoints, metres, current LIDAR_TOP frame, from the initial noise of key
        (eval_seed, sample token, draw). Only the read-outs the planner uses run (P's decoder for the predicted
        ego status), as in the closed-loop agent."""
        noise = keyed_noise(self.eval_seed, batch["sample_token"], draw).to(self.device)
        return self.policy.plan({**batch, "action_noise": noise}, ego_status_source=ego_status_source,
                                prefix_outputs=False)["trajectory"]

    def on_test_start(self) -> None:
        # After the checkpoint (float) is restored and the EMA callback swapped its weights in.
        quantize_frozen(self.policy, self.eval_quantize)

    def on_predict_start(self) -> None:
        quantize_frozen(self.policy, self.eval_quantize)

    def on_test_epoch_start(self) -> None:
        from vlga.metrics.evaluation import EvaluationBuilder

        self._evaluation = EvaluationBuilder()

    def test_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        """Scores the policy under each ego-status source (``eval_draws`` plans per sample, the same noises for
        both sources), and the reference planners on the same samples."""
        evaluation = self._evaluation
        evaluation.add_samples(batch["sample_token"], batch.get("scene_description"))
        for source in self.eval_ego_sources:
            setting = PLANNER_SOURCES[source]
            for draw in range(self.eval_draws):
                evaluation.add("policy", setting, self.plan(batch, source, draw), batch, draw)
            evaluation.add("constant_velocity", setting, constant_velocity_baseline(batch, source), batch)
            evaluation.add("standing_still", setting, torch.zeros_like(batch["ego_fut_traj"]), batch)

    def on_test_epoch_end(self) -> None:
        from vlga.metrics.evaluation import PLANNERS, merge

        evaluation = self._evaluation.build()
        if self.trainer.world_size > 1:  # each rank scored its own samples
            parts = [None] * self.trainer.world_size
            torch.distributed.all_gather_object(parts, evaluation)
            evaluation = merge(parts)
        results = evaluation.results("policy")  # the mean over draws
        for label, per_protocol in results.items():
            source = next(s for s, name in PLANNER_SOURCES.items() if name == label)
            for protocol, values in per_protocol.items():
                for k, v in values.items():
                    self.log(f"test/{source}/{protocol}/{k}", v, sync_dist=False)
        if self.trainer.is_global_zero:
            from vlga.metrics.evaluation import mean_and_std
            from vlga.metrics.report import draw_spread_table, per_kind_table, planning_table, write_report

            baselines = {p: evaluation.results(p) for p in PLANNERS if p != "policy"}
            kinds = {p: evaluation.per_kind(p) for p in PLANNERS}
            per_kind = None if kinds["policy"] is None else kinds
            spread = mean_and_std(evaluation.draw_results())[1] if self.eval_draws > 1 else None
            print("\n" + planning_table(results, baselines))
            if spread is not None:
                print(draw_spread_table(spread, self.eval_draws))
            if per_kind is not None:
                print(per_kind_table(per_kind))
            out = Path(self.report_dir or self._report_directory())
            draws = {"count": self.eval_draws, "seed": self.eval_seed, "std": spread}
            paths = write_report(results, out, baselines, per_kind, evaluation.to_json(), draws)
            print(f"planning metrics written to {paths[0]} and {paths[1]}")

    def _report_directory(self) -> str:
        ckpt = getattr(self.trainer, "ckpt_path", None)
        if ckpt:
            return str(Path(ckpt).parent)
        return self.trainer.log_dir or self.trainer.default_root_dir

    def predict_step(self, batch: dict[str, Any], batch_idx: int) -> dict[str, Any]:
        """Planned trajectories (B, 6, 2) per ego-status source (draw 0 of ``vlga test``'s noises); ``vlga
        predict`` writes them as JSON."""
        out = {"sample_token": list(batch["sample_token"])}
        for source in self.eval_ego_sources:
            out[f"trajectory_{source}"] = self.plan(batch, source).float().cpu()
        self._predictions.append(out)
        return out

    def on_predict_epoch_start(self) -> None:
        self._predictions = []

    def on_predict_epoch_end(self) -> None:
        rows = [{"sample_token": token, **{k: v[i].tolist() for k, v in out.items() if k != "sample_token"}}
                for out in self._predictions for i, token in enumerate(out["sample_token"])]
        path = Path(self.report_dir or self._report_directory()) / f"predictions_rank{self.global_rank}.json"
        atomic_write_bytes(path, json.dumps(rows, indent=1).encode())
        print(f"predictions for {len(rows)} samples written to {path}")


class NonFiniteLossError(ValueError):
    """A training loss became NaN or inf; raised before the optimizer step, so no checkpoint holds it."""


def _check_finite(total: torch.Tensor, parts: dict[str, torch.Tensor], step: int) -> None:
    if bool(torch.isfinite(total)):
        return
    bad = [k for k, v in parts.items() if not bool(torch.isfinite(v).all())]
    term, value = (bad[0], parts[bad[0]]) if bad else ("total", total)
    raise NonFiniteLossError(f"step {step}: loss term '{term}' is {float(value)}; training stopped before "
                             f"the update and the last good last.ckpt is kept (continue with --ckpt_path last "
                             f"after lowering model.optimizer.lr or fixing the data)")


def _plain(obj: Any) -> Any:
    """Hyper-parameters as plain containers, so checkpoints load with ``weights_only=True``."""
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj
