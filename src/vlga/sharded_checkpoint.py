"""A sharded run's checkpoint: a ``torch.distributed.checkpoint`` (DCP) directory in which each rank writes and
reads only its own shards, beside ``meta.pt`` (everything that is no tensor: loops, callbacks,
hyper-parameters), so resuming VLGA-Large holds about one shard of weights, AdamW state and EMA per rank in
host memory, not the whole checkpoint (no training framework here; :class:`vlga.training.strategy.
ShardedStrategy` calls it).

Layout of ``<name>.ckpt/``: ``.metadata`` and one ``__<rank>_0.distcp`` per rank (DCP's), ``meta.pt``
(rank 0, ``torch.save``). The tensors sit under the top-level keys ``state_dict`` (the module's, ``policy.``
names), ``vlga_ema`` (names relative to the experts) and ``optimizer_<i>``. Nothing is unpickled: DCP's own
planner reads non-tensor entries (an optimizer's param groups) with ``weights_only=False``; this one reads
them weights-only, as every vlga read is.
"""

from __future__ import annotations

import io
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
import torch.distributed.checkpoint as dcp
from torch.distributed.checkpoint import DefaultLoadPlanner, FileSystemReader
from torch.distributed.checkpoint._traverse import set_element  # private: what DCP's own planner calls here
from torch.distributed.checkpoint.api import CheckpointException
from torch.distributed.checkpoint.metadata import TensorStorageMetadata
from torch.distributed.checkpoint.planner import ReadItem

from vlga.weights import CheckpointError

#: The non-tensor part of a sharded checkpoint, written by rank 0.
META = "meta.pt"


def is_sharded_checkpoint(path: str | Path) -> bool:
    path = Path(path)
    return path.is_dir() and (path / ".metadata").is_file() and (path / META).is_file()


class WeightsOnlyLoadPlanner(DefaultLoadPlanner):
    """DCP's default load planner with its non-tensor entries read ``weights_only=True``."""

    def load_bytes(self, read_item: ReadItem, value: io.BytesIO) -> None:
        obj = torch.load(value, weights_only=True)
        if self.flatten_state_dict:
            set_element(self.original_state_dict, self.mappings[read_item.dest_index.fqn], obj)
        else:
            self.state_dict[read_item.dest_index.fqn] = obj


def tensor_infos(path: str | Path, top: str) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
    """name -> (global shape, dtype) of the tensors saved under the top-level key ``top``, from DCP's metadata
    alone (nothing of the shards is read)."""
    saved = FileSystemReader(str(path)).read_metadata().state_dict_metadata
    prefix = f"{top}."
    return {k[len(prefix):]: (tuple(item.size), item.properties.dtype) for k, item in saved.items()
            if k.startswith(prefix) and isinstance(item, TensorStorageMetadata)}


def save(path: str | Path, tensors: Mapping[str, Any], meta: Mapping[str, Any], is_rank_zero: bool,
         barrier: Callable[[], None], write_meta: Callable[[Mapping[str, Any], Path], None]) -> None:
    """Every rank writes its shards of ``tensors`` (DTensors: the local shard; plain tensors: rank 0's copy)
    into a staging directory; rank 0 writes ``meta`` there (``write_meta(meta, file)``) and renames it onto
    ``path``. A kill while the shards are written leaves the previous checkpoint at ``path`` as it was; one
    between the two renames (the old directory aside, the new one in place) leaves it as ``.<name>.old``
    (a directory cannot be replaced by one rename as a file can)."""
    path = Path(path)
    staging = path.with_name(f".{path.name}.partial")
    if is_rank_zero:
        shutil.rmtree(staging, ignore_errors=True)
    barrier()
    dcp.save(dict(tensors), checkpoint_id=str(staging))
    if is_rank_zero:
        write_meta(meta, staging / META)
        old = path.with_name(f".{path.name}.old")
        shutil.rmtree(old, ignore_errors=True)
        if path.is_dir():
            path.rename(old)
        elif path.exists():  # a whole-tensor file of an earlier run
            path.unlink()
        staging.rename(path)
        shutil.rmtree(old, ignore_errors=True)
    barrier()


def load_into(path: str | Path, state: dict[str, Any]) -> None:
    """Read the saved values of ``state``'s entries into them in place: for a DTensor, only the rank's own
    shard is read. Every rank calls it (a collective)."""
    _read(path, state, no_dist=False)


def read_whole(path: str | Path, tops: tuple[str, ...] = ("state_dict", "vlga_ema")) -> dict[str, Any]:
    """The checkpoint in one process, without a process group (``vlga export``, ``vlga test`` on one device):
    ``meta.pt`` plus the whole CPU tensors under ``tops`` (optimizer state is left out)."""
    path = Path(path)
    out = dict(torch.load(path / META, map_location="cpu", weights_only=True))
    state = {top: {name: torch.empty(shape, dtype=dtype) for name, (shape, dtype) in tensor_infos(path, top).items()}
             for top in tops}
    state = {top: part for top, part in state.items() if part}
    _read(path, state, no_dist=True)
    return {**out, **state}


def _read(path: Path, state: dict[str, Any], no_dist: bool) -> None:
    try:
        dcp.load(state, checkpoint_id=str(path), planner=WeightsOnlyLoadPlanner(), no_dist=no_dist)
    except (Exception, CheckpointException) as err:  # DCP's (no Exception) wraps each rank's own failure
        failures = list(err.failures.values()) if isinstance(err, CheckpointException) else []
        cause = failures[0][0] if failures else err
        line = (str(cause).strip().splitlines() or [type(cause).__name__])[0]
        raise CheckpointError(f"{path}: not a readable sharded checkpoint ({type(cause).__name__}: {line})") from err
