"""Lightning's FSDP2 strategy with vlga's sharding plan and vlga's sharded checkpoints (VLGA-Large's configs use it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lightning.fabric.strategies.model_parallel import _rekey_optimizer_state_if_needed
from lightning.pytorch.strategies import ModelParallelStrategy
from lightning.pytorch.trainer.states import TrainerFn
from torch.distributed.checkpoint.state_dict import (StateDictOptions, get_model_state_dict,
                                                     get_optimizer_state_dict, set_model_state_dict,
                                                     set_optimizer_state_dict)
from torch.distributed.tensor import DTensor

from vlga import sharded_checkpoint, weights
from vlga.weights import TensorInfo


class ShardedStrategy(ModelParallelStrategy):
    """FSDP2 over every device (no tensor parallelism) with :func:`vlga.sharding.shard_policy`, applied by
    ``VLGAModule.configure_model``. ``last.ckpt`` is a :mod:`vlga.sharded_checkpoint` directory: each rank
    writes and, resuming, reads only its shards of the trained weights, AdamW's state and the EMA, so host
    memory per rank stays about one shard; the frozen parts the experts reload from their own files stay out
    of it as under DDP. ``vlga test`` and ``vlga export`` read it on one process too, and this strategy still
    reads a whole-tensor ``.ckpt`` (a DDP run's) on every rank."""

    def __init__(self, process_group_backend: str | None = None, **kwargs: Any):
        super().__init__(data_parallel_size="auto", tensor_parallel_size=1, save_distributed_checkpoint=True,
                         process_group_backend=process_group_backend, **kwargs)
        self._read_sharded = False

    def setup_environment(self) -> None:
        self._data_parallel_size = len(self.parallel_devices) * self.num_nodes  # every device shards
        super().setup_environment()

    @property
    def lightning_restore_optimizer(self) -> bool:
        return True

    def save_checkpoint(self, checkpoint: dict[str, Any], filepath, storage_options: Any | None = None) -> None:
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__} takes no storage_options")
        tensors = {"state_dict": checkpoint.pop("state_dict"), "vlga_ema": checkpoint.pop("vlga_ema", {}),
                   **{f"optimizer_{i}": s for i, s in enumerate(checkpoint.pop("optimizer_states", []))}}
        sharded_checkpoint.save(Path(self.broadcast(str(filepath))), tensors, checkpoint, self.is_global_zero,
                                self.barrier, self.checkpoint_io.save_checkpoint)

    def load_checkpoint(self, checkpoint_path, weights_only: bool | None = None) -> dict[str, Any]:
        path = Path(self.broadcast(str(checkpoint_path)))
        self._read_sharded = sharded_checkpoint.is_sharded_checkpoint(path)
        if not self._read_sharded:
            return self.checkpoint_io.load_checkpoint(path)
        meta = self.checkpoint_io.load_checkpoint(path / sharded_checkpoint.META)
        own = get_model_state_dict(self.model)  # this rank's shards, the replicated tensors whole
        saved = sharded_checkpoint.tensor_infos(path, "state_dict")
        # Names and shapes checked against DCP's metadata before any shard is read (as every weights file is).
        weights.check({k: TensorInfo(*v) for k, v in saved.items()}, {k: TensorInfo.of(v) for k, v in own.items()},
                      str(path), optional=tuple(meta.get("vlga_external", {})))
        state: dict[str, Any] = {"state_dict": {k: own[k] for k in saved}}
        params = dict(self.lightning_module.policy.experts.named_parameters())
        ema = sharded_checkpoint.tensor_infos(path, "vlga_ema")
        if ema:
            state["vlga_ema"] = {n: params[n].detach().clone() for n in ema}
        fitting = self.lightning_module.trainer.state.fn == TrainerFn.FITTING
        optimizers = self.optimizers if fitting else []
        for i, optimizer in enumerate(optimizers):
            state[f"optimizer_{i}"] = get_optimizer_state_dict(self.model, optimizer)
        sharded_checkpoint.load_into(path, state)  # each rank reads its own shards
        set_model_state_dict(self.model, state["state_dict"], options=StateDictOptions(strict=False))
        for i, optimizer in enumerate(optimizers):
            set_optimizer_state_dict(self.model, optimizer, state[f"optimizer_{i}"])
        loaded = {**meta, "state_dict": state["state_dict"],
                  "optimizer_states": [state[f"optimizer_{i}"] for i in range(len(optimizers))]}
        if ema:
            loaded["vlga_ema"] = state["vlga_ema"]
        return loaded

    def load_model_state_dict(self, checkpoint: dict[str, Any], strict: bool = True) -> None:
        if self._read_sharded:  # load_checkpoint put each rank's shards in place
            return
        # DTensor values are this model's own shards, put there by VLGAModule.on_load_checkpoint for the frozen
        # parts reloaded from their files: nothing to copy. The module has checked every name and shape.
        state = {k: v for k, v in checkpoint["state_dict"].items() if not isinstance(v, DTensor)}
        set_model_state_dict(self.model, state, options=StateDictOptions(full_state_dict=True, strict=False))

    def load_optimizer_state_dict(self, checkpoint: dict[str, Any]) -> None:
        if self._read_sharded:
            return
        for optimizer, state in zip(self.optimizers, checkpoint["optimizer_states"]):
            set_optimizer_state_dict(self.model, optimizer, _rekey_optimizer_state_if_needed(state, self.model),
                                     options=StateDictOptions(full_state_dict=True))
