"""Named U-expert sizes: YAML-ready UnderstandingConfig blocks (architecture only, no weights)."""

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
    # CPU demo, seconds per step; pairs with the generated demo tokenizer (1024 ids).
    "tiny": {
        "vocab_size": 1024, "hidden_size": 64, "intermediate_size": 128, "num_layers": 2, "num_heads": 4,
        "num_kv_heads": 2, "head_dim": 16, "tie_word_embeddings": True, "rope_theta": 5_000_000.0,
        "mrope_section": [4, 2, 2],
        "vision": {"depth": 2, "hidden_size": 32, "intermediate_size": 64, "num_heads": 2,
                   "out_hidden_size": 64, "num_position_embeddings": 64, "deepstack_visual_indexes": [0]},
    },
    # Qwen/Qwen3-VL-2B-Instruct
    "2b": {
        **_QWEN_TEXT_COMMON, "hidden_size": 2048, "intermediate_size": 6144, "num_layers": 28,
        "num_heads": 16, "tie_word_embeddings": True,
        "vision": {**_QWEN_VISION_COMMON, "depth": 24, "hidden_size": 1024, "intermediate_size": 4096,
                   "out_hidden_size": 2048, "deepstack_visual_indexes": [5, 11, 17]},
    },
    # Qwen/Qwen3-VL-8B-Instruct
    "8b": {
        **_QWEN_TEXT_COMMON, "hidden_size": 4096, "intermediate_size": 12288, "num_layers": 36,
        "num_heads": 32, "tie_word_embeddings": False,
        "vision": {**_QWEN_VISION_COMMON, "depth": 27, "hidden_size": 1152, "intermediate_size": 4304,
                   "out_hidden_size": 4096, "deepstack_visual_indexes": [8, 16, 24]},
    },
}
