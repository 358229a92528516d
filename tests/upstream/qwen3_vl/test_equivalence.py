"""vlga's native Qwen3-VL, run through the MoT, reproduces transformers' Qwen3-VL layer by layer."""

import json

import numpy as np
import pytest
import torch

from vlga.upstream.qwen3_vl import patchify
from vlga.upstream.qwen3_vl.config import Qwen3VLVisionConfig
from vlga.experts.understanding import load_qwen3_vl
from vlga.mot import MoT, MoTConfig


def run_both(reference, batch_size=2):
    model, directory = reference
    expert = load_qwen3_vl(directory, compute_logits=True).eval()
    batch = expert.example_batch(batch_size, torch.Generator().manual_seed(1))
    batch["command"] = torch.arange(batch_size) % 3
    # The demo tokenizer was trained on this trajectory's text: a shorter prompt, so padding is exercised.
    batch["ego_past_traj"][0] = torch.tensor([[0.5 * i - 3.0, 2.5 * i - 9.75] for i in range(4)])
    batch = expert.processor(batch)
    ours, theirs = {}, {}

    post_layer = expert.post_layer

    def capture(index, hidden, stream):
        ours[index] = hidden
        return post_layer(index, hidden, stream)

    expert.post_layer = capture
    hooks = [layer.register_forward_hook(lambda m, a, out, i=i: theirs.__setitem__(i, out))
             for i, layer in enumerate(model.model.language_model.layers)]
    cfg = expert.config
    mot = MoT({"understanding": expert}, MoTConfig(cfg.rope_theta, cfg.mrope_section))
    with torch.no_grad():
        stream = expert.embed(batch, {})
        out = mot({"understanding": stream}).hidden["understanding"]
        logits = expert.read(out, stream, batch)["logits"]
        pixels, grid = patchify(batch["images"][:, cfg.view_order], cfg.vision)
        ids = stream.extras["input_ids"]
        ref = model(input_ids=ids, attention_mask=stream.valid.long(), pixel_values=pixels.flatten(0, 1),
                    image_grid_thw=torch.tensor([[1, *grid]] * pixels.shape[0]),
                    mm_token_type_ids=(ids == model.config.image_token_id).int(), output_hidden_states=True)
    for h in hooks:
        h.remove()
    return expert, stream, ours, theirs, out, logits, ref


def test_every_layer_and_the_logits_match_transformers(reference):
    expert, stream, ours, theirs, out, logits, ref = run_both(reference)
    valid = stream.valid
    assert not valid.all(), "the two prompts should differ in length so right padding is exercised"
    torch.testing.assert_close(stream.tokens[valid], ref.hidden_states[0][valid], atol=1e-5, rtol=1e-4)
    assert len(ours) == len(theirs) == expert.config.num_layers
    for i in range(expert.config.num_layers):
        torch.testing.assert_close(ours[i][valid], theirs[i][valid], atol=1e-4, rtol=1e-4, msg=f"layer {i}")
    torch.testing.assert_close(out[valid], ref.hidden_states[-1][valid], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(logits[valid], ref.logits[valid], atol=1e-4, rtol=1e-4)


def test_without_deepstack_the_outputs_diverge_so_the_comparison_covers_it(reference):
    expert, stream, _, _, out, _, ref = run_both(reference)
    stream.extras["deepstack"] = [torch.zeros_like(f) for f in stream.extras["deepstack"]]
    cfg = expert.config
    mot = MoT({"understanding": expert}, MoTConfig(cfg.rope_theta, cfg.mrope_section))
    with torch.no_grad():
        plain = mot({"understanding": stream}).hidden["understanding"]
    valid = stream.valid
    assert (plain[valid] - ref.hidden_states[-1][valid]).abs().max() > 1e-2


def _manual_patches(image: np.ndarray, p=16, m=2, t=2) -> np.ndarray:
    """Independent reference: walk merge blocks row-major, patches inside them row-major."""
    c, h, w = image.shape
    rows = []
    for bh in range(h // (p * m)):
        for bw in range(w // (p * m)):
            for ih in range(m):
                for iw in range(m):
                    y, x = (bh * m + ih) * p, (bw * m + iw) * p
                    patch = image[:, y:y + p, x:x + p]
                    rows.append(np.stack([patch] * t, axis=1).reshape(-1))
    return np.stack(rows)


def test_patchify_matches_the_documented_layout():
    cfg = Qwen3VLVisionConfig()
    images = torch.rand(1, 2, 3, 64, 96)
    patches, grid = patchify(images, cfg)
    assert grid == (4, 6) and patches.shape == (2, 24, 3 * 2 * 16 * 16)
    for v in range(2):
        expected = _manual_patches(((images[0, v] - 0.5) / 0.5).numpy())
        np.testing.assert_allclose(patches[v].numpy(), expected, atol=1e-6)


def test_patchify_matches_transformers_image_processor():
    import PIL  # noqa: F401 - the test extra installs Pillow for transformers' image processor
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import Qwen2VLImageProcessorPil

    processor = Qwen2VLImageProcessorPil(patch_size=16, temporal_patch_size=2, merge_size=2,
                                         image_mean=[0.5] * 3, image_std=[0.5] * 3)
    image = np.random.default_rng(0).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    ref = processor(images=[image], do_resize=False, return_tensors="np")
    ours, grid = patchify(torch.from_numpy(image).permute(2, 0, 1)[None, None].float() / 255.0,
                          Qwen3VLVisionConfig())
    assert ref["image_grid_thw"].tolist() == [[1, *grid]]
    np.testing.assert_allclose(ours[0].numpy(), ref["pixel_values"], atol=1e-5)


def test_image_sides_must_be_multiples_of_32():
    with pytest.raises(ValueError, match="not a multiple of 32"):
        patchify(torch.rand(1, 6, 3, 544, 950), Qwen3VLVisionConfig())


def test_checkpoint_is_sharded_so_the_index_is_exercised(reference):
    _, directory = reference
    index = json.loads((directory / "model.safetensors.index.json").read_text())
    assert len(set(index["weight_map"].values())) > 1
