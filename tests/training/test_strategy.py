"""The strategy each VLGA-Large overlay names builds without a GPU and its plan wraps and trains the policy."""

import importlib

import pytest
import torch
import torch.distributed as dist
import yaml
from lightning.fabric.strategies.model_parallel import _setup_device_mesh
from lightning.pytorch.strategies import ModelParallelStrategy
from torch.distributed.fsdp import FSDPModule

from test_configs import CONFIGS
from test_sharding import TINY, build, halves
from vlga.policy import load_policy_config
from vlga.training.module import VLGAModule

LARGE = sorted(str(p.relative_to(CONFIGS)) for d in ("nuscenes", "bench2drive")
               for p in (CONFIGS / d).glob("*_large.yaml"))


@pytest.fixture
def world_of_one(tmp_path):
    dist.init_process_group("gloo", init_method=f"file://{tmp_path}/pg", rank=0, world_size=1)
    yield
    dist.destroy_process_group()


def test_large_overlays_strategy_builds_and_its_plan_trains_the_policy(world_of_one):
    # (tests/test_configs.py validates the whole overlay with the CLI's parser)
    assert LARGE
    strategies = []
    for overlay in LARGE:
        spec = yaml.safe_load((CONFIGS / overlay).read_text())["trainer"]["strategy"]
        module_name, _, cls = spec["class_path"].rpartition(".")
        strategies.append(getattr(importlib.import_module(module_name), cls)(**spec.get("init_args", {})))
        assert isinstance(strategies[-1], ModelParallelStrategy), overlay
    assert len({type(s) for s in strategies}) == 1  # one plan to check below
    # The mesh the strategy builds on one CPU device; VLGAModule.configure_model applies the plan on it.
    strategy = strategies[0]
    strategy._data_parallel_size = 1
    mesh = _setup_device_mesh(strategy._data_parallel_size, strategy._tensor_parallel_size, 1,
                              torch.device("cpu"))
    _, joint = build()
    module = VLGAModule(load_policy_config(TINY), joint)
    module.policy.experts["understanding"].to(torch.bfloat16)
    module._device_mesh = mesh  # what the strategy hands the module before configure_model
    module.configure_model()
    policy = module.policy
    geometry = policy.experts["geometry"]
    units = (policy, geometry.layers[0].mlp.down_proj, geometry.pointmap_decoder)
    assert all(isinstance(m, FSDPModule) for m in units)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss, _ = policy(halves(policy)[0], joint.active)
    loss.backward()
    grads = [p.grad for p in policy.parameters() if p.requires_grad]
    assert all(g is not None for g in grads) and any(bool(g.to_local().abs().sum()) for g in grads)
