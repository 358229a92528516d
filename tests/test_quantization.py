"""Quantized frozen experts on the tiny policy: what is swapped, and strict export -> load round trips."""

import copy
import dataclasses
import re
from pathlib import Path

import pytest
import torch
from torch import nn

from vlga.checkpoints import export_safetensors, load_policy
from vlga.cli import main
from vlga.config import ConfigError
from vlga.data.datamodule import NuScenesDataModule
from vlga.nn.quantized import QuantizedLinear
from vlga.policy import VLGAPolicy, load_policy_config
from vlga.quantization import quantize_frozen
from vlga.weights import CheckpointError

TINY = str(Path(__file__).parents[1] / "configs/model/tiny.yaml")


def tiny_policy() -> VLGAPolicy:
    torch.manual_seed(0)
    return VLGAPolicy(load_policy_config(TINY)).eval()


@pytest.fixture(scope="module")
def batch():
    dm = NuScenesDataModule(batch_size=1)
    dm.processor = tiny_policy().processor()
    dm.setup("validate")
    out = dm.on_after_batch_transfer(next(iter(dm.val_dataloader())), 0)
    return {**out, "action_noise": torch.randn(1, 6, 2, generator=torch.Generator().manual_seed(0))}


def linears(module: nn.Module) -> dict[str, nn.Module]:
    return {n: m for n, m in module.named_modules() if isinstance(m, (nn.Linear, QuantizedLinear))}


def test_only_the_frozen_experts_are_quantized():
    float_policy, policy = tiny_policy(), tiny_policy()
    rng = torch.get_rng_state()
    replaced = quantize_frozen(policy, "int8")
    # the global generator (evaluation's flow-matching noise) is untouched, so quantized runs stay paired
    assert torch.equal(torch.get_rng_state(), rng)
    experts = policy.experts
    for part in (experts["understanding"], experts["perception"], experts["geometry"].backbone):
        kinds = {type(m) for m in linears(part).values()}
        assert kinds == {QuantizedLinear}
    assert len(replaced) == sum(len(linears(p)) for p in
                                (experts["understanding"], experts["perception"], experts["geometry"].backbone))
    # G's trained parts and the planner A: the same float layers with the same weights
    before = float_policy.state_dict()
    for name in ("action", "geometry"):
        for key, value in experts[name].state_dict().items():
            if not key.startswith("backbone."):
                assert torch.equal(value, before[f"mot.experts.{name}.{key}"]), key
        kept = [m for n, m in linears(experts[name]).items() if not n.startswith("backbone")]
        assert kept and all(isinstance(m, nn.Linear) for m in kept)
    with pytest.raises(ValueError, match="belongs to the planner 'action'"):
        quantize_frozen(tiny_policy(), "int8", parts=("action",))
    with pytest.raises(ConfigError, match="quantize: 'int4' is not one of none, int8, int8_dynamic, fp8"):
        quantize_frozen(tiny_policy(), "int4")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A float policy and the training checkpoint holding it (float weights and its policy config)."""
    policy = tiny_policy()
    ckpt = tmp_path_factory.mktemp("run") / "run.ckpt"
    torch.save({"state_dict": {f"policy.{k}": v for k, v in policy.state_dict().items()},
                "hyper_parameters": {"policy": dataclasses.asdict(policy.config)}}, ckpt)
    return policy, ckpt


@pytest.mark.parametrize("mode", ["int8", "fp8"])
def test_a_quantized_export_loads_strictly_into_the_same_model(tmp_path, batch, source, mode):
    policy, ckpt = source
    out = tmp_path / "q.safetensors"
    assert main(["export", "--ckpt", str(ckpt), "--out", str(out), "--quantize", mode]) == 0
    in_memory = copy.deepcopy(policy)
    quantize_frozen(in_memory, mode)
    loaded = load_policy(out, TINY, quantize=mode).eval()
    expected = {k: v for k, v in in_memory.state_dict().items() if ".pointmap_decoder." not in k}
    state = loaded.state_dict()
    assert set(expected) <= set(state)
    for key, value in expected.items():
        # (compared as float: exact for int8 and FP8, which have no equality kernel of their own)
        assert state[key].dtype == value.dtype and torch.equal(state[key].float(), value.float()), key
    weight = "mot.experts.perception.layers.0.self_attn.q_proj.weight"
    assert state[weight].dtype == {"int8": torch.int8, "fp8": torch.float8_e4m3fn}[mode]
    assert torch.equal(loaded.plan(batch)["trajectory"], in_memory.plan(batch)["trajectory"])


def test_a_float_export_into_a_quantized_model_and_the_reverse_fail_in_one_line(tmp_path, source):
    float_file, int8_file = tmp_path / "float.safetensors", tmp_path / "int8.safetensors"
    policy = copy.deepcopy(source[0])
    export_safetensors(policy, float_file)
    quantize_frozen(policy, "int8")
    export_safetensors(policy, int8_file)
    for path, mode, found, expects in ((float_file, "int8", "torch.float32", "int8"),
                                       (int8_file, "none", "torch.int8", "float")):
        with pytest.raises(CheckpointError) as err:
            load_policy(path, TINY, quantize=mode)
        message = str(err.value)
        assert "\n" not in message and message.startswith(f"{path}: ")
        assert re.search(r"'mot\.experts\.(understanding|perception|geometry\.backbone)\.[\w.]*weight' "
                         f"is {found}, the model expects {expects}", message), message


def test_vlga_test_quantizes_the_restored_float_weights_and_a_bad_mode_is_one_line(tmp_path):
    from vlga.closed_loop.config import load_agent_config
    from vlga.training.module import VLGAModule
    from vlga.training.stage import Stage

    stage = Stage({"action.flow": 1.0, "geometry.pointmap": 0.1}, ["geometry.*", "action.*"])
    module = VLGAModule(load_policy_config(TINY), stage, eval_quantize="fp8")
    q_proj = module.policy.experts["perception"].layers[0].self_attn.q_proj
    float_weight = q_proj.weight.detach().clone()
    module.on_test_start()  # Lightning calls it once the checkpoint is restored
    quantized = module.policy.experts["perception"].layers[0].self_attn.q_proj
    assert isinstance(quantized, QuantizedLinear) and quantized.mode == "fp8"
    torch.testing.assert_close(quantized.dequantized(), float_weight, rtol=2 ** -4, atol=1e-6)
    assert type(module.policy.experts["action"].layers[0].self_attn.q_proj) is nn.Linear
    with pytest.raises(ConfigError, match="model.eval_quantize: 'int4' is not one of"):
        VLGAModule(load_policy_config(TINY), stage, eval_quantize="int4")
    agent = tmp_path / "agent.yaml"
    agent.write_text("checkpoint: run.ckpt\nquantize: int4\n")
    with pytest.raises(ConfigError, match=r"agent.yaml.quantize: 'int4' is not one of none, int8, int8_dynamic, fp8"):
        load_agent_config(agent)
