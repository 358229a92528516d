"""The golden vectors of generate_goldens.py and the helpers that turn them into a UniDriveVLA release."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import safe_open

from vlga.text.tokenizer import demo_tokenizer

DATA = Path(__file__).parent / "data"
GOLDEN = DATA / "unidrivevla_tiny.safetensors"
MODEL = DATA / "unidrivevla_tiny.yaml"


class Golden:
    def __init__(self, path: Path):
        with safe_open(str(path), framework="pt") as f:
            self.tensors = {k: f.get_tensor(k) for k in f.keys()}
            self.meta = f.metadata()

    def section(self, name: str) -> dict[str, torch.Tensor]:
        return {k[len(name) + 1:]: v for k, v in self.tensors.items() if k.startswith(name + "/")}


def qwen_dir(path: Path, model_config: dict) -> Path:
    """A Hugging Face-style Qwen3-VL directory (config.json + tokenizer) for the golden's tiny U."""
    u = model_config["experts"]["understanding"]["config"]
    tok = demo_tokenizer()
    config = {
        "model_type": "qwen3_vl", "tie_word_embeddings": True,
        "image_token_id": tok.token_to_id("<|image_pad|>"), "video_token_id": tok.token_to_id("<|video_pad|>"),
        "vision_start_token_id": tok.token_to_id("<|vision_start|>"),
        "vision_end_token_id": tok.token_to_id("<|vision_end|>"),
        "text_config": {"vocab_size": 1018, "hidden_size": u["hidden_size"],
                        "intermediate_size": u["intermediate_size"], "num_hidden_layers": u["num_layers"],
                        "num_attention_heads": u["num_heads"], "num_key_value_heads": u["num_kv_heads"],
                        "head_dim": u["head_dim"], "rms_norm_eps": 1e-6,
                        "rope_scaling": {"rope_type": "default", "mrope_interleaved": True,
                                         "mrope_section": u["mrope_section"], "rope_theta": u["rope_theta"]}},
        "vision_config": {**u["vision"], "patch_size": 16, "temporal_patch_size": 2, "spatial_merge_size": 2,
                          "in_channels": 3, "hidden_act": "gelu_pytorch_tanh"},
    }
    path.mkdir()
    (path / "config.json").write_text(json.dumps(config))
    tok.save(str(path / "tokenizer.json"))
    return path


def deepspeed_file(path: Path, weights: dict[str, torch.Tensor]) -> Path:
    """The golden weights as DeepSpeed saves a model: under 'module', keys prefixed 'module.'."""
    torch.save({"module": {f"module.{k}": v for k, v in weights.items()}, "global_steps": 10}, path)
    return path
