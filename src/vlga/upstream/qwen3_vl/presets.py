"""Named U-expert sizes: UnderstandingConfig blocks a YAML names with ``preset: qwen3_vl_2b`` (architecture
only, no weights); the one place these sizes are written."""

from __future__ import annotations

from typing import Any

_QWEN_VISION_COMMON: dict[str, Any] = {
    "num_heads": 16, "patch_size": 16, "temporal_patch_size": 2, "spatial_merge_size": 2,
    "num_position_embeddings": 2304, "hidden_act": "gelu_pytorch_tanh",
    "image_mean": [0.5, 0.5, 0.5], "image_std": [0.5, 0.5, 0.5],
}
_QWEN_TEXT_COMMON: dict[str, Any] = {
    "vocab_size": 151936, "num_kv_heads": 8, "head_dim": 128, "rms_norm_eps": 1e-6,
    "rope_theta": 5_000_000.0, "mrope_section": [24, 20, 20],
}

QWEN3_VL_PRESETS: dict[str, dict[str, Any]] = {
    # The UnderstandingConfig defaults: CPU demo, seconds per step; pairs with the demo tokenizer (1024 ids).
    "qwen3_vl_tiny": {},
    # Qwen/Qwen3-VL-2B-Instruct
    "qwen3_vl_2b": {
        **_QWEN_TEXT_COMMON, "hidden_size": 2048, "intermediate_size": 6144, "num_layers": 28,
        "num_heads": 16, "tie_word_embeddings": True,
        "vision": {**_QWEN_VISION_COMMON, "depth": 24, "hidden_size": 1024, "intermediate_size": 4096,
                   "out_hidden_size": 2048, "deepstack_visual_indexes": [5, 11, 17]},
    },
    # Qwen/Qwen3-VL-8B-Instruct
    "qwen3_vl_8b": {
        **_QWEN_TEXT_COMMON, "hidden_size": 4096, "intermediate_size": 12288, "num_layers": 36,
        "num_heads": 32, "tie_word_embeddings": False,
        "vision": {**_QWEN_VISION_COMMON, "depth": 27, "hidden_size": 1152, "intermediate_size": 4304,
                   "out_hidden_size": 4096, "deepstack_visual_indexes": [8, 16, 24]},
    },
}
