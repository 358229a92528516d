"""vlga convert-unidrivevla on a checkpoint with UniDriveVLA's full key set (its own model definition at tiny
sizes, from generate_goldens.py): every tensor is mapped or dropped with a reason; anything else fails naming
it; nesting, prefixes and LoRA are handled; nothing is overwritten."""

from __future__ import annotations

import json
import re

import pytest
import torch
import yaml
from safetensors.torch import load_file
from udv_golden import MODEL, deepspeed_file, qwen_dir

from vlga.upstream.unidrivevla.checkpoint import lora_pair
from vlga.weights import CheckpointError
from vlga.cli import main
from vlga.convert.unidrivevla import convert

LORA_ALPHA = 8.0  # the golden's lora_cfg (r = 4)


@pytest.fixture(scope="module")
def weights(golden) -> dict[str, torch.Tensor]:
    return golden.section("weights")


@pytest.fixture
def qwen(tmp_path):
    return qwen_dir(tmp_path / "qwen", yaml.safe_load(MODEL.read_text()))


def run(tmp_path, qwen, weights, name="ckpt.pt", **kw):
    return convert(deepspeed_file(tmp_path / name, weights), tmp_path / f"out_{name}", qwen, MODEL,
                   lora_alpha=LORA_ALPHA, **kw)


def test_every_tensor_is_mapped_merged_or_dropped_with_a_reason(converted, weights):
    out, _ = converted
    report = json.loads((out / "conversion_report.json").read_text())
    seen = set(report["mapped"]) | set(report["merged_lora"]) | set(report["dropped"])
    assert seen == set(weights) and len(seen) == len(report["mapped"]) + len(report["merged_lora"]) + len(
        report["dropped"])
    reasons = {re.sub(r"\.\d+\.", ".N.", k): why for k, why in report["dropped"].items()}
    assert any("temporal" in why for why in reasons.values())
    assert all("occupancy" in why for k, why in reasons.items() if ".occ_decoder." in k)
    assert "checked equal" in reasons["planning_head.unified_decoder.ego_anchor_encoder.pos_fc.N.weight"]
    assert "tied" in reasons["planning_head.qwen3_vl_with_expert.qwen3_vl.lm_head.weight"]
    # Every LoRA factor went into the weight beside it.
    assert len(report["merged_lora"]) == sum(".lora_" in k for k in weights) > 0
    # The outputs hold exactly what the experts and U's directory load.
    assert set(load_file(str(out / "perception.safetensors"))) == {
        v.split(":", 1)[1] for v in report["mapped"].values() if v.startswith("perception:")}
    assert (out / "understanding" / "tokenizer.json").is_file()
    config = json.loads((out / "understanding" / "config.json").read_text())
    assert config["text_config"]["vocab_size"] == 1024  # resized as UniDriveVLA resized its embedding


def test_lora_is_merged_as_w_plus_scaled_b_a(converted, weights):
    out, _ = converted
    u = load_file(str(out / "understanding" / "model.safetensors"))
    base = "planning_head.qwen3_vl_with_expert.qwen3_vl.model.language_model.base_model.model."
    key = base + "layers.1.mlp.down_proj.base_layer.weight"
    a, b = (weights[k] for k in lora_pair(key))
    expected = weights[key] + LORA_ALPHA / a.shape[0] * b @ a
    torch.testing.assert_close(u["model.language_model.layers.1.mlp.down_proj.weight"], expected)
    assert not torch.allclose(expected, weights[key])


def test_merged_release_and_state_dict_nesting_give_the_same_weights(tmp_path, qwen, weights, converted):
    """A checkpoint saved after LoRAMergeHook (plain Qwen keys) under 'state_dict', without prefixes."""
    merged = {}
    lm = "planning_head.qwen3_vl_with_expert.qwen3_vl.model.language_model."
    for key, value in weights.items():
        if ".lora_" in key:
            continue
        if key.endswith(".base_layer.weight"):
            a, b = (weights[k] for k in lora_pair(key))
            value = value + LORA_ALPHA / a.shape[0] * b @ a
            key = key.replace(".base_layer.weight", ".weight")
        merged[key.replace(lm + "base_model.model.", lm)] = value
    torch.save({"state_dict": merged, "meta": {"epoch": 3}}, tmp_path / "merged.pth")
    convert(tmp_path / "merged.pth", tmp_path / "out", qwen, MODEL, lora_alpha=LORA_ALPHA)
    ref_dir, _ = converted
    for name in ("understanding/model.safetensors", "perception.safetensors", "action.safetensors"):
        ours, ref = load_file(str(tmp_path / "out" / name)), load_file(str(ref_dir / name))
        assert ours.keys() == ref.keys()
        for k in ref:
            torch.testing.assert_close(ours[k], ref[k], msg=k)


def test_missing_key_fails_naming_it(tmp_path, qwen, weights):
    key = "planning_head.unified_decoder.fc_before.weight"
    with pytest.raises(CheckpointError, match=re.escape(f"missing key '{key}'")):
        run(tmp_path, qwen, {k: v for k, v in weights.items() if k != key})
    assert not (tmp_path / "out_ckpt.pt").exists()


def test_unexpected_key_fails_naming_it(tmp_path, qwen, weights):
    key = "planning_head.some_new_head.weight"
    with pytest.raises(CheckpointError, match=re.escape(f"unexpected key '{key}'")):
        run(tmp_path, qwen, {**weights, key: torch.zeros(3)})


def test_a_shape_the_model_config_does_not_build_fails(tmp_path, qwen, weights):
    key = "planning_head.det_proj_up.weight"
    with pytest.raises(CheckpointError, match=re.escape(f"'{key}' has shape [32, 8]")):
        run(tmp_path, qwen, {**weights, key: torch.zeros(32, 8)})


def test_shared_copies_must_agree(tmp_path, qwen, weights):
    key = "planning_head.unified_decoder.ego_anchor_encoder.pos_fc.0.weight"
    with pytest.raises(CheckpointError, match="differs from"):
        run(tmp_path, qwen, {**weights, key: weights[key] + 1.0})


def test_ema_shadows_are_dropped_or_used(tmp_path, qwen, weights):
    key = "planning_head.det_proj_up.bias"
    shadow = {"ema_" + k.replace(".", "_"): v + 1.0 for k, v in weights.items() if k == key}
    report = run(tmp_path, qwen, {**weights, **shadow}, name="plain.pt")
    assert "EMAHook" in report.dropped[next(iter(shadow))]
    run(tmp_path, qwen, {**weights, **shadow}, name="ema.pt", ema=True)
    plain = load_file(str(tmp_path / "out_plain.pt" / "perception.safetensors"))["front_end.det_up.bias"]
    ema = load_file(str(tmp_path / "out_ema.pt" / "perception.safetensors"))["front_end.det_up.bias"]
    torch.testing.assert_close(ema, plain + 1.0)


def test_cli_refuses_an_existing_output_and_reports_one_line(tmp_path, qwen, weights, capsys):
    ckpt = deepspeed_file(tmp_path / "ckpt.pt", weights)
    (tmp_path / "taken").mkdir()
    args = ["convert-unidrivevla", str(ckpt), "--out", str(tmp_path / "taken"), "--qwen", str(qwen), "--model",
            str(MODEL), "--lora-alpha", str(LORA_ALPHA)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refusing to overwrite" in err[0]
    args[3] = str(tmp_path / "fresh")
    assert main(args) == 0
    assert "mapped" in capsys.readouterr().out and (tmp_path / "fresh" / "action.safetensors").is_file()


def test_a_pickled_object_is_refused(tmp_path, qwen):
    torch.save({"module": {"x": torch.zeros(1)}, "hook": object()}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="not a plain weights-only file"):
        convert(tmp_path / "evil.pt", tmp_path / "out", qwen, MODEL)
