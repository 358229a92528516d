"""A run's checkpoints, saved and loaded in one place: atomic writes, weights-only reads, and ``last.ckpt``
at every step a preempted, stopped or finished run may need to continue from.

Every checkpoint the trainer writes or reads goes through :class:`AtomicCheckpointIO` (a sharded strategy
hooks its own IO here); :class:`RunCheckpoint` decides when ``last.ckpt`` is written.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import torch
from lightning.fabric.plugins.io.torch_io import TorchCheckpointIO
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import SaveConfigCallback

from vlga import weights
from vlga.atomic import atomic_write
from vlga.sharded_checkpoint import is_sharded_checkpoint, read_whole

#: Exit status of a run stopped by SIGTERM after saving (128 + the signal number, as a shell reports it).
SIGTERM_EXIT = 143


def counted_steps(trainer) -> int:
    """The run's optimizer steps (``trainer.estimated_stepping_batches``), leaving the train loader unbuilt.

    Counting builds the fit loop's train loader, and Lightning (2.6) hands a resumed run's saved loader
    position only to a loader it builds after the loops are restored, which is later than the optimizers are
    configured; a kept loader would restart a resumed epoch from its first batch.
    """
    total = int(trainer.estimated_stepping_batches)
    trainer.fit_loop._combined_loader = None  # private: no public hook lies between the count and the restore
    return total


class AtomicCheckpointIO(TorchCheckpointIO):
    """``torch.save`` into a synced temporary file renamed onto the target, so a write that fails midway (a
    full disk, a kill) leaves the previous ``last.ckpt`` as it was; reads are ``weights_only`` through
    :func:`vlga.weights.read_file` (nothing is unpickled; a bad file is one CheckpointError line); a sharded
    run's checkpoint directory (:mod:`vlga.sharded_checkpoint`) reads as its weights, EMA and metadata."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path, storage_options: Any | None = None) -> None:
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__} takes no storage_options")
        atomic_write(path, lambda f: torch.save(checkpoint, f))

    def load_checkpoint(self, path, map_location: Any = None, weights_only: bool | None = None) -> dict[str, Any]:
        if weights_only is False:
            raise weights.CheckpointError(f"{path}: vlga loads checkpoints weights-only; weights_only=False "
                                          f"is not supported")
        if is_sharded_checkpoint(path):  # a sharded run's, read whole on one process (evaluation: no optimizer)
            return read_whole(path)
        state = weights.read_file(path)
        if not isinstance(state, dict):
            raise weights.CheckpointError(f"{path}: not a Lightning checkpoint (a {type(state).__name__})")
        return state


class RunCheckpoint(ModelCheckpoint):
    """``last.ckpt`` (atomically, see :class:`AtomicCheckpointIO`) after every ``every_n_train_steps``-th
    optimizer step, after each epoch's last batch and the run's last step, and on SIGTERM, after which the
    process exits with status 143. All are written at the end of a training batch, the point from which
    Lightning resumes mid-epoch exactly. ``save_top_k``: also keep that many ``{epoch}-{step}.ckpt``."""

    def __init__(self, every_n_train_steps: int = 500, save_top_k: int = 0, dirpath: str | None = None):
        super().__init__(dirpath=dirpath, filename="{epoch}-{step}", save_last=True, save_top_k=save_top_k,
                         every_n_train_steps=every_n_train_steps)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        loop = trainer.fit_loop.epoch_loop
        every = self._every_n_train_steps
        due = (every > 0 and trainer.global_step % every == 0) or loop.batch_progress.is_last_batch \
            or loop._is_training_done or trainer.should_stop or trainer.received_sigterm
        if due and not self._should_skip_saving_checkpoint(trainer):
            candidates = self._monitor_candidates(trainer)
            if self.save_top_k:
                self._save_topk_checkpoint(trainer, candidates)
            self._save_last_checkpoint(trainer, candidates)
        if trainer.received_sigterm:
            where = Path(self.last_model_path) if self.last_model_path else None
            print(f"stopped by SIGTERM at step {trainer.global_step}; saved {where}; continue with "
                  f"`--ckpt_path last`", file=sys.stderr)
            raise SystemExit(SIGTERM_EXIT)

    def on_save_checkpoint(self, trainer, pl_module, checkpoint: dict[str, Any]) -> None:
        # After an epoch's last batch the next batch is the next epoch's first; a loader stopped by
        # limit_train_batches (or drop_last) still holds its place in the finished epoch, which a resumed run
        # must not continue from: it starts the next epoch afresh, as the uninterrupted run does.
        if trainer.fit_loop.epoch_loop.batch_progress.is_last_batch:
            checkpoint.get("loops", {}).get("fit_loop", {}).get("state_dict", {}).pop("combined_loader", None)

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        """Saved at the epoch's last batch already."""

    def on_validation_end(self, trainer, pl_module) -> None:
        """Checkpoints are step-driven; validation neither triggers nor defers one."""


class RunConfigSave(SaveConfigCallback):
    """The resolved config, saved as ``config.yaml`` into the run's log directory; a run without a logger has
    none (Lightning would fall back to the working directory and overwrite a user's own ``config.yaml``)."""

    def setup(self, trainer, pl_module, stage: str) -> None:
        if trainer.logger is not None:
            super().setup(trainer, pl_module, stage)
