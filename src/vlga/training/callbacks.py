"""EMA of the trainable weights as a Lightning callback (the module supplies it: ``configure_callbacks``)."""

from __future__ import annotations

import lightning.pytorch as pl
import torch
from lightning.pytorch.callbacks import Callback
from torch.distributed.fsdp import FSDPModule

from vlga import ema
from vlga.training.strategy import ShardedStrategy


def expert_parameters(pl_module: pl.LightningModule):
    """(name relative to the experts, parameter), e.g. ``geometry.layers.0.mlp.up_proj.weight``."""
    for name, p in pl_module.policy.experts.named_parameters():
        yield name, p


class EMA(Callback):
    """Exponential moving average of the *trainable* parameters only.

    Lightning's WeightAveraging deep-copies the whole module, which would duplicate the frozen VLM and geometry
    backbone (16 GB at 8B); this keeps one shadow tensor per trainable parameter. The momentum ramps linearly
    from 1 (copy) to ``momentum`` over ``warmup_steps`` optimizer steps (paper: 2e-4, 2000). Validation, test
    and export use the averaged weights. Under sharding (FSDP2) each shadow is a shard like its parameter and
    is gathered whole into whole-tensor checkpoints, and written shard by shard into a sharded strategy's.
    """

    def __init__(self, momentum: float = 2e-4, warmup_steps: int = 2000):
        self.momentum = momentum
        self.warmup_steps = warmup_steps
        self.shadow: dict[str, torch.Tensor] | None = None
        self._backup: dict[str, torch.Tensor] | None = None
        self._last_step = -1

    def momentum_at(self, step: int) -> float:
        ramp = max(0.0, 1.0 - step / max(1, self.warmup_steps))
        return self.momentum + (1.0 - self.momentum) * ramp

    def on_fit_start(self, trainer, pl_module):
        if self.shadow is None:
            self.shadow = ema.shadow_of(expert_parameters(pl_module))
        self._last_step = trainer.global_step

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if trainer.global_step == self._last_step:  # accumulating: no optimizer step yet
            return
        self._last_step = trainer.global_step
        ema.update(self.shadow, dict(expert_parameters(pl_module)), self.momentum_at(trainer.global_step - 1))

    def _swap(self, pl_module) -> None:
        shadow = self.shadow if self.shadow is not None else getattr(pl_module, "loaded_ema", None)
        if not shadow:
            return
        if isinstance(pl_module.policy, FSDPModule):  # FSDP2 leaves its root unit gathered after a forward
            pl_module.policy.reshard()
        params = dict(expert_parameters(pl_module))
        if self._backup is None and shadow is not self.shadow:  # a checkpoint's, placed as the parameters are
            shadow = ema.placed(shadow, params)
        with torch.no_grad():
            if self._backup is None:
                self._backup = {n: params[n].detach().clone() for n in shadow}
                for n, s in shadow.items():
                    params[n].copy_(s)
            else:
                for n, b in self._backup.items():
                    params[n].copy_(b)
                self._backup = None

    # Evaluation runs on the averaged weights: swap them in at the start, back out at the end.
    def on_validation_start(self, trainer, pl_module):
        self._swap(pl_module)

    def on_validation_end(self, trainer, pl_module):
        self._swap(pl_module)

    def on_test_start(self, trainer, pl_module):
        self._swap(pl_module)

    def on_test_end(self, trainer, pl_module):
        self._swap(pl_module)

    def on_predict_start(self, trainer, pl_module):
        self._swap(pl_module)

    def on_predict_end(self, trainer, pl_module):
        self._swap(pl_module)

    def on_save_checkpoint(self, trainer, pl_module, checkpoint):
        if self.shadow is not None:  # a sharded strategy writes each rank's shards, the others whole tensors
            sharded = isinstance(trainer.strategy, ShardedStrategy)
            checkpoint["vlga_ema"] = dict(self.shadow) if sharded else ema.gathered(self.shadow)

    def state_dict(self):
        return {"last_step": self._last_step}

    def load_state_dict(self, state_dict):
        self._last_step = state_dict.get("last_step", -1)

    def on_load_checkpoint(self, trainer, pl_module, checkpoint):
        state = checkpoint.get("vlga_ema")
        if state is not None:
            self.shadow = ema.placed(state, dict(expert_parameters(pl_module)))
