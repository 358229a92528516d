"""Sizes by name: a YAML block ``preset: <name>`` starts from the named preset and overrides it field by field
(nested blocks key by key); an unknown name is one line listing the known ones."""

import pytest
import torch

from vlga import experts
from vlga.upstream.qwen3_vl import QWEN3_VL_PRESETS
from vlga.config import ConfigError, from_dict, resolve_preset
from vlga.experts.understanding import UnderstandingConfig


def test_overrides_replace_fields_and_merge_nested_blocks():
    block = resolve_preset({"preset": "qwen3_vl_2b", "num_layers": 4, "vision": {"depth": 18}}, QWEN3_VL_PRESETS, "u")
    config = from_dict(UnderstandingConfig, block, "u")
    published = from_dict(UnderstandingConfig, QWEN3_VL_PRESETS["qwen3_vl_2b"], "2b")
    assert (config.num_layers, config.vision.depth) == (4, 18)
    assert config.hidden_size == published.hidden_size == 2048
    assert config.vision.hidden_size == published.vision.hidden_size == 1024
    assert config.vision.deepstack_visual_indexes == published.vision.deepstack_visual_indexes
    assert QWEN3_VL_PRESETS["qwen3_vl_2b"]["num_layers"] == 28  # the preset itself is left alone


def test_a_block_without_preset_is_taken_as_written():
    assert resolve_preset({"num_layers": 4}, QWEN3_VL_PRESETS, "u") == {"num_layers": 4}
    assert resolve_preset(None, QWEN3_VL_PRESETS, "u") == {}


def test_the_registry_resolves_presets_by_name():
    with torch.device("meta"):
        expert = experts.build("understanding", "understanding", {"preset": "qwen3_vl_8b", "num_layers": 4})
    assert (expert.config.hidden_size, expert.config.num_layers, expert.config.num_heads) == (4096, 4, 32)
    with pytest.raises(ConfigError) as err:
        experts.build("understanding", "understanding", {"preset": "qwen3_vl_4b"})
    assert str(err.value) == ("model.policy.experts.understanding.config.preset: unknown preset 'qwen3_vl_4b' "
                              "(available: qwen3_vl_tiny, qwen3_vl_2b, qwen3_vl_8b)")
