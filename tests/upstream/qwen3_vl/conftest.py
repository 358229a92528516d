"""A tiny random Qwen3-VL saved by transformers (the reference), shared by the checkpoint tests."""

from pathlib import Path

import pytest
import torch

from vlga.experts.understanding import UnderstandingConfig
from vlga.text.tokenizer import demo_tokenizer

TINY = UnderstandingConfig()  # the qwen3_vl_tiny preset


def reference_config():
    import transformers
    tok = demo_tokenizer()
    vision = TINY.vision
    return transformers.Qwen3VLConfig(
        text_config=dict(vocab_size=TINY.vocab_size, hidden_size=TINY.hidden_size,
                         intermediate_size=TINY.intermediate_size, num_hidden_layers=TINY.num_layers,
                         num_attention_heads=TINY.num_heads, num_key_value_heads=TINY.num_kv_heads,
                         head_dim=TINY.head_dim, rms_norm_eps=1e-6,
                         rope_parameters={"rope_type": "default", "rope_theta": TINY.rope_theta,
                                          "mrope_section": TINY.mrope_section, "mrope_interleaved": True}),
        vision_config=dict(depth=vision.depth, hidden_size=vision.hidden_size,
                           intermediate_size=vision.intermediate_size, num_heads=vision.num_heads,
                           out_hidden_size=vision.out_hidden_size,
                           num_position_embeddings=vision.num_position_embeddings,
                           deepstack_visual_indexes=vision.deepstack_visual_indexes, patch_size=16,
                           temporal_patch_size=2, spatial_merge_size=2),
        image_token_id=tok.token_to_id("<|image_pad|>"), video_token_id=tok.token_to_id("<|video_pad|>"),
        vision_start_token_id=tok.token_to_id("<|vision_start|>"),
        vision_end_token_id=tok.token_to_id("<|vision_end|>"), tie_word_embeddings=True)


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> tuple:
    """(transformers model in eval mode, its sharded checkpoint directory with the demo tokenizer.json)."""
    import transformers
    torch.manual_seed(0)
    model = transformers.Qwen3VLForConditionalGeneration(reference_config()).eval()
    with torch.no_grad():  # off the init values (norms at 1, zero biases), so a swapped tensor shows
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    directory = Path(tmp_path_factory.mktemp("qwen3_vl_tiny"))
    model.save_pretrained(directory, max_shard_size="100KB")
    demo_tokenizer().save(str(directory / "tokenizer.json"))
    return model, directory
