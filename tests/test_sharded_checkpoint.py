"""A sharded checkpoint directory reads back whole on one process and never unpickles what it holds."""

import pytest
import torch
import torch.distributed.checkpoint as dcp

from vlga.sharded_checkpoint import META, is_sharded_checkpoint, load_into, read_whole
from vlga.weights import CheckpointError


class Payload:
    """What a tampered checkpoint could hold: unpickling it would create ``marker``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def write(path, extra):
    weights = {"policy.w": torch.arange(6.0).reshape(3, 2)}
    dcp.save({"state_dict": weights, "vlga_ema": {"w": torch.ones(3, 2)}, **extra}, checkpoint_id=str(path),
             no_dist=True)
    torch.save({"global_step": 7}, path / META)
    return weights


def test_read_whole_on_one_process(tmp_path):
    weights = write(tmp_path / "last.ckpt", {"optimizer_0": {"param_groups": [{"lr": 1e-3, "params": ["w"]}]}})
    assert is_sharded_checkpoint(tmp_path / "last.ckpt")
    got = read_whole(tmp_path / "last.ckpt")
    assert got["global_step"] == 7 and "optimizer_0" not in got
    assert torch.equal(got["state_dict"]["policy.w"], weights["policy.w"])
    assert torch.equal(got["vlga_ema"]["w"], torch.ones(3, 2))


def test_non_tensor_entries_are_read_weights_only(tmp_path):
    marker = tmp_path / "executed"
    write(tmp_path / "last.ckpt", {"optimizer_0": {"param_groups": Payload(marker)}})
    with pytest.raises(CheckpointError, match="last.ckpt: not a readable sharded checkpoint"):
        load_into(tmp_path / "last.ckpt", {"optimizer_0": {"param_groups": None}})
    assert not marker.exists()
