"""The 2B / 8B presets are the published Qwen3-VL architectures (counted on the meta device, no memory)."""

import pytest
import torch

from vlga.upstream.qwen3_vl import QWEN3_VL_PRESETS, patchify
from vlga.config import from_dict
from vlga.experts.understanding import UnderstandingExpert
from vlga.text.prompt import DrivingPrompt
from vlga.text.tokenizer import demo_tokenizer

# Parameter totals of Qwen/Qwen3-VL-2B-Instruct and Qwen/Qwen3-VL-8B-Instruct (safetensors metadata).
PUBLISHED = {"qwen3_vl_2b": 2_127_532_032, "qwen3_vl_8b": 8_767_123_696}


def build_on_meta(name):
    config = from_dict(UnderstandingExpert.Config, QWEN3_VL_PRESETS[name], name)
    with torch.device("meta"):
        return UnderstandingExpert(config)


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_parameter_count_matches_the_published_model(name):
    expert = build_on_meta(name)
    count = sum(p.numel() for p in expert.parameters())
    assert count == PUBLISHED[name], f"{name}: {count:,} parameters"


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_six_views_at_544x960_give_510_vision_tokens_each(name):
    expert = build_on_meta(name)
    with torch.device("meta"):
        patches, grid = patchify(torch.empty(1, 6, 3, 544, 960), expert.config.vision)
        tokens, deepstack, _ = expert.visual(patches, grid)
    assert grid == (34, 60)
    assert tokens.shape == (6, 510, expert.config.hidden_size)
    assert [d.shape for d in deepstack] == [tokens.shape] * 3
    prompt = DrivingPrompt(demo_tokenizer())(510, 2, [(0.0, 0.0)] * 4)
    assert sum(prompt.is_image) == 6 * 510


def test_tiny_preset_fits_the_demo_tokenizer():
    tiny = from_dict(UnderstandingExpert.Config, QWEN3_VL_PRESETS["qwen3_vl_tiny"], "tiny")
    assert demo_tokenizer().get_vocab_size(with_added_tokens=True) <= tiny.vocab_size
