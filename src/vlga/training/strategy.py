"""Lightning's FSDP2 strategy with vlga's sharding plan and vlga's checkpoints (VLGA-Large's configs use it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lightning.fabric.strategies.model_parallel import _rekey_optimizer_state_if_needed
from lightning.pytorch.strategies import ModelParallelStrategy
from torch.distributed.checkpoint.state_dict import (StateDictOptions, set_model_state_dict,
                                                     set_optimizer_state_dict)
from torch.distributed.tensor import DTensor


class ShardedStrategy(ModelParallelStrategy):
    """FSDP2 over every device (no tensor parallelism) with :func:`vlga.sharding.shard_policy`, applied by
    ``VLGAModule.configure_model``. Checkpoints hold whole tensors: rank 0 writes ``last.ckpt`` through the
    trainer's CheckpointIO (atomic), every rank reads it weights-only, so ``vlga test``, ``vlga export`` and
    a DDP run read a sharded run's checkpoint like any other, and the frozen parts the experts reload from
    their own files stay out of it as under DDP."""

    def __init__(self, process_group_backend: str | None = None, **kwargs: Any):
        super().__init__(data_parallel_size="auto", tensor_parallel_size=1, save_distributed_checkpoint=False,
                         process_group_backend=process_group_backend, **kwargs)

    def setup_environment(self) -> None:
        self._data_parallel_size = len(self.parallel_devices) * self.num_nodes  # every device shards
        super().setup_environment()

    @property
    def lightning_restore_optimizer(self) -> bool:
        return True

    def load_checkpoint(self, checkpoint_path, weights_only: bool | None = None) -> dict[str, Any]:
        return self.checkpoint_io.load_checkpoint(Path(self.broadcast(checkpoint_path)))

    def load_model_state_dict(self, checkpoint: dict[str, Any], strict: bool = True) -> None:
        # DTensor values are this model's own shards, put there by VLGAModule.on_load_checkpoint for the frozen
        # parts reloaded from their files: nothing to copy. The module has checked every name and shape.
        state = {k: v for k, v in checkpoint["state_dict"].items() if not isinstance(v, DTensor)}
        set_model_state_dict(self.model, state, options=StateDictOptions(full_state_dict=True, strict=False))

    def load_optimizer_state_dict(self, checkpoint: dict[str, Any]) -> None:
        for optimizer, state in zip(self.optimizers, checkpoint["optimizer_states"]):
            set_optimizer_state_dict(self.model, optimizer, _rekey_optimizer_state_if_needed(state, self.model),
                                     options=StateDictOptions(full_state_dict=True))
