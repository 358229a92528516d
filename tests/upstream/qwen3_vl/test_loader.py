"""Checkpoint directories: strict key/shape checks before anything runs, and clear one-line errors."""

import json
import re
import shutil

import pytest
import torch
from safetensors.torch import load_file, save_file

from vlga.upstream.qwen3_vl import QWEN3_VL_PRESETS
from vlga.upstream.qwen3_vl.checkpoint import expert_fields, load_weights, shard_files
from vlga.config import from_dict
from vlga.experts.understanding import UnderstandingExpert, load_qwen3_vl
from vlga.weights import CheckpointError


def single_file_copy(directory, tmp_path, edit):
    """Merge the shards into one model.safetensors after ``edit(state)``; keep config and tokenizer."""
    state = {}
    for file in shard_files(directory):
        state.update(load_file(str(file)))
    edit(state)
    for name in ("config.json", "tokenizer.json"):
        shutil.copy(directory / name, tmp_path / name)
    save_file(state, str(tmp_path / "model.safetensors"))
    return tmp_path


def test_loads_every_tensor_from_the_shards(reference):
    model, directory = reference
    expert = load_qwen3_vl(directory)
    ref = model.state_dict()
    torch.testing.assert_close(expert.layers[1].mlp.up_proj.weight,
                               ref["model.language_model.layers.1.mlp.up_proj.weight"])
    torch.testing.assert_close(expert.visual.blocks[0].attn.qkv.bias,
                               ref["model.visual.blocks.0.attn.qkv.bias"])
    assert not any(p.is_meta for p in expert.parameters())
    assert expert.lm_head is None  # tied: the logits use embed_tokens


def test_single_file_checkpoint_loads(reference, tmp_path):
    _, directory = reference
    expert = load_qwen3_vl(single_file_copy(directory, tmp_path, lambda state: None))
    assert expert.config.num_layers == 2 and expert.config.mrope_section == [4, 2, 2]


def test_missing_tensor_is_named(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path,
                            lambda s: s.pop("model.language_model.layers.1.self_attn.k_norm.weight"))
    with pytest.raises(CheckpointError,
                       match=r"1 missing \(first: 'model.language_model.layers.1.self_attn.k_norm.weight'\)"):
        load_qwen3_vl(path)


def test_unexpected_tensor_is_named(reference, tmp_path):
    _, directory = reference
    extra = {"model.visual.extra.weight": torch.ones(2)}
    path = single_file_copy(directory, tmp_path, lambda s: s.update(extra))
    with pytest.raises(CheckpointError, match=r"1 unexpected \(first: 'model.visual.extra.weight'\)"):
        load_qwen3_vl(path)


def test_misshaped_tensor_is_named(reference, tmp_path):
    _, directory = reference
    key = "model.language_model.layers.0.mlp.gate_proj.weight"
    path = single_file_copy(directory, tmp_path, lambda s: s.update({key: s[key][:-1]}))
    expected = f"1 mis-shaped (first: '{key}' is [127, 64], the model expects [128, 64])"
    with pytest.raises(CheckpointError, match=re.escape(expected)) as info:
        load_qwen3_vl(path)
    assert "\n" not in str(info.value)


def test_directory_without_config_says_so(tmp_path):
    with pytest.raises(CheckpointError, match="no config.json"):
        load_qwen3_vl(tmp_path)


def test_non_qwen3_vl_config_says_so(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"model_type": "llama"}))
    with pytest.raises(CheckpointError, match="model_type 'llama', not 'qwen3_vl'"):
        load_qwen3_vl(tmp_path)


def test_unknown_override_names_the_key(reference):
    _, directory = reference
    with pytest.raises(ValueError, match="unknown key 'hidden'"):
        load_qwen3_vl(directory, hidden=3)


def test_non_strict_loading_ignores_unexpected_tensors(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: s.update({"lm_head.weight": torch.ones(1024, 64)}))
    expert = UnderstandingExpert(UnderstandingExpert.Config())
    load_weights(expert, path, strict=False)
    torch.testing.assert_close(expert.norm.weight, load_file(str(path / "model.safetensors"))[
        "model.language_model.norm.weight"])


def test_tokenizer_disagreeing_with_the_checkpoint_is_rejected(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: None)
    config = json.loads((path / "config.json").read_text())
    (path / "config.json").write_text(json.dumps(dict(config, image_token_id=config["image_token_id"] + 1)))
    expected = "image_token_id = 13, but the tokenizer maps <|image_pad|> to 12"
    with pytest.raises(CheckpointError, match=re.escape(expected)):
        load_qwen3_vl(path)


def test_tied_checkpoint_may_store_its_head(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: s.update(
        {"lm_head.weight": s["model.language_model.embed_tokens.weight"].clone()}))
    assert load_qwen3_vl(path).lm_head is None


# Qwen/Qwen3-VL-2B-Instruct's config.json as published (transformers 4.57 layout: rope_scaling + rope_theta).
PUBLISHED_2B_CONFIG = {
    "architectures": ["Qwen3VLForConditionalGeneration"], "image_token_id": 151655, "model_type": "qwen3_vl",
    "text_config": {
        "attention_bias": False, "attention_dropout": 0.0, "bos_token_id": 151643, "dtype": "bfloat16",
        "eos_token_id": 151645, "head_dim": 128, "hidden_act": "silu", "hidden_size": 2048,
        "initializer_range": 0.02, "intermediate_size": 6144, "max_position_embeddings": 262144,
        "model_type": "qwen3_vl_text", "num_attention_heads": 16, "num_hidden_layers": 28,
        "num_key_value_heads": 8, "rms_norm_eps": 1e-06,
        "rope_scaling": {"mrope_interleaved": True, "mrope_section": [24, 20, 20], "rope_type": "default"},
        "rope_theta": 5000000, "tie_word_embeddings": True, "use_cache": True, "vocab_size": 151936},
    "tie_word_embeddings": True, "video_token_id": 151656,
    "vision_config": {
        "deepstack_visual_indexes": [5, 11, 17], "depth": 24, "hidden_act": "gelu_pytorch_tanh",
        "hidden_size": 1024, "in_channels": 3, "initializer_range": 0.02, "intermediate_size": 4096,
        "model_type": "qwen3_vl", "num_heads": 16, "num_position_embeddings": 2304, "out_hidden_size": 2048,
        "patch_size": 16, "spatial_merge_size": 2, "temporal_patch_size": 2},
    "vision_end_token_id": 151653, "vision_start_token_id": 151652,
}


def test_published_2b_config_reads_as_the_2b_preset(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps(PUBLISHED_2B_CONFIG))
    config = UnderstandingExpert.Config
    assert from_dict(config, expert_fields(tmp_path), "2b") == from_dict(config, QWEN3_VL_PRESETS["qwen3_vl_2b"], "2b")


def test_missing_vision_tensor_is_named_as_in_the_checkpoint(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: s.pop("model.visual.pos_embed.weight"))
    with pytest.raises(CheckpointError, match=r"1 missing \(first: 'model.visual.pos_embed.weight'\)"):
        load_qwen3_vl(path)


def test_tensor_of_the_wrong_dtype_kind_is_named_from_the_header(reference, tmp_path):
    _, directory = reference
    key = "model.language_model.norm.weight"
    path = single_file_copy(directory, tmp_path, lambda s: s.update({key: s[key].to(torch.int64)}))
    with pytest.raises(CheckpointError, match=re.escape(f"1 of the wrong dtype (first: '{key}' is torch.int64, "
                                                         "the model expects float)")):
        load_qwen3_vl(path)


def test_snapshot_without_its_tokenizer_is_refused(reference, tmp_path):
    """The demo tokenizer's special ids agree with this snapshot's config, so falling back to it would run on
    wrong token ids silently: a checkpoint's tokenizer.json is required, and the message names it."""
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: None)
    (path / "tokenizer.json").unlink()
    with pytest.raises(FileNotFoundError) as exc:
        load_qwen3_vl(path)
    message = str(exc.value)
    assert str(path / "tokenizer.json") in message and "missing" in message and "\n" not in message


def test_tokenizer_beyond_the_embedding_table_is_refused(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: None)
    from tokenizers import Tokenizer

    tok = Tokenizer.from_file(str(path / "tokenizer.json"))
    tok.add_tokens([f"<extra_{i}>" for i in range(8)])
    tok.save(str(path / "tokenizer.json"))
    with pytest.raises(ValueError, match="beyond vocab_size 1024"):
        load_qwen3_vl(path)


def test_unreadable_tokenizer_is_one_line(reference, tmp_path):
    _, directory = reference
    path = single_file_copy(directory, tmp_path, lambda s: None)
    (path / "tokenizer.json").write_text('{"version": "1.0", "model": ')
    with pytest.raises(ValueError, match="tokenizer.json: not a readable tokenizer.json") as exc:
        load_qwen3_vl(path)
    assert "\n" not in str(exc.value)
