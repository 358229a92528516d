"""The understanding expert beyond the generic contract: prompt stream, view order, DeepStack, logits."""

import pytest
import torch

from vlga import experts
from vlga.experts.understanding import UnderstandingExpert
from vlga.mot import MoT, MoTConfig
from vlga.text.tokenizer import demo_tokenizer


@pytest.fixture(scope="module")
def expert():
    return UnderstandingExpert(UnderstandingExpert.Config()).eval()


def batch_for(expert, size=2, seed=0):
    return expert.example_batch(size, torch.Generator().manual_seed(seed))


def test_registered_and_buildable_from_yaml():
    assert experts.get("understanding") is UnderstandingExpert
    built = experts.build("u", "understanding", {"num_layers": 1, "compute_logits": True,
                                                "vision": {"depth": 1, "deepstack_visual_indexes": [0]}})
    assert built.config.vision.depth == 1 and len(built.layers) == 1
    assert UnderstandingExpert.position_rule == "own" and UnderstandingExpert.frozen_parts == ("visual",)
    assert built.pattern == "causal" and built.sees == ()


def test_stream_is_right_padded_with_image_tokens_per_view(expert):
    batch = batch_for(expert)
    batch["ego_past_traj"][0] = torch.tensor([[0.5 * i - 3.0, 2.5 * i - 9.75] for i in range(4)])
    batch = expert.processor(batch)
    with torch.no_grad():
        s = expert.embed(batch, {})
    b, n, d = s.tokens.shape
    assert d == expert.config.hidden_size and s.position_ids.shape == (3, b, n)
    lengths = s.valid.sum(1)
    assert lengths[0] < lengths[1]
    for i in range(b):
        assert s.valid[i, :lengths[i]].all() and not s.valid[i, lengths[i]:].any()
    image_id = expert.tokenizer.token_to_id("<|image_pad|>")
    assert torch.equal(s.extras["visual_mask"], s.extras["input_ids"] == image_id)
    assert (s.extras["visual_mask"].sum(1) == 6 * 6).all()  # 64x96 images: 2x3 merged tokens per view
    # Image tokens carry vision features, not the pad embedding.
    first_image_token = s.tokens[0][s.extras["visual_mask"][0]][0]
    assert not torch.allclose(first_image_token, expert.embed_tokens.weight[image_id])


def test_prompt_slots_follow_the_unidrivevla_view_order(expert):
    batch = batch_for(expert, size=1)
    changed = dict(batch, images=batch["images"].clone())
    changed["images"][:, 2] = 1.0 - changed["images"][:, 2]  # CAM_FRONT_LEFT, the second prompt slot
    with torch.no_grad():
        a, b = expert.embed(batch, {}), expert.embed(changed, {})
    mask = a.extras["visual_mask"][0]
    diff = (a.tokens[0][mask] - b.tokens[0][mask]).abs().amax(-1).view(6, -1).amax(-1)
    assert diff[1] > 0 and torch.all(diff[[0, 2, 3, 4, 5]] == 0)


def test_post_layer_adds_deepstack_only_at_image_tokens_of_the_first_layers(expert):
    with torch.no_grad():
        s = expert.embed(batch_for(expert), {})
    hidden = torch.randn_like(s.tokens)
    moved = expert.post_layer(0, hidden, s) - hidden
    mask = s.extras["visual_mask"]
    assert (moved[~mask] == 0).all() and (moved[mask].abs().amax(-1) > 0).all()
    assert torch.equal(expert.post_layer(1, hidden, s), hidden)


def test_logits_only_when_asked():
    cfg = UnderstandingExpert.Config(compute_logits=True)
    with_logits = UnderstandingExpert(cfg).eval()
    batch = batch_for(with_logits)
    mot = MoT({"understanding": with_logits}, MoTConfig(cfg.rope_theta, cfg.mrope_section))
    with torch.no_grad():
        s = with_logits.embed(batch, {})
        out = with_logits.read(mot({"understanding": s}).hidden["understanding"], s, batch)
    assert out["logits"].shape == (*s.tokens.shape[:2], cfg.vocab_size)
    with_logits.config.compute_logits = False
    assert set(with_logits.read(out["hidden"], s, batch)) == {"hidden"}


def test_training_reaches_the_decoder_layers():
    expert = UnderstandingExpert(UnderstandingExpert.Config())
    batch = batch_for(expert)
    mot = MoT({"understanding": expert}, MoTConfig(rope_theta=5e6, mrope_section=[4, 2, 2]))
    s = expert.embed(batch, {})
    mot({"understanding": s}).hidden["understanding"][s.valid].pow(2).mean().backward()
    assert expert.layers[0].self_attn.q_proj.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("images, match", [
    (torch.rand(1, 5, 3, 64, 96), r"images must be \(B, 6, 3, H, W\)"),
    (torch.rand(1, 6, 3, 64, 90), "not a multiple of 32"),
])
def test_bad_images_are_rejected(expert, images, match):
    batch = dict(batch_for(expert, size=1), images=images)
    with pytest.raises(ValueError, match=match):
        expert.embed(batch, {})


def test_view_settings_must_cover_every_view():
    with pytest.raises(ValueError, match="must cover num_views"):
        UnderstandingExpert(UnderstandingExpert.Config(view_order=[0, 1, 2, 3, 4, 4]))


def test_tokenizer_file_is_used(tmp_path):
    path = tmp_path / "tokenizer.json"
    demo_tokenizer().save(str(path))
    expert = UnderstandingExpert(UnderstandingExpert.Config(tokenizer=str(path)))
    assert expert.tokenizer.get_vocab_size() == demo_tokenizer().get_vocab_size()


def test_tokenizer_larger_than_the_vocabulary_is_rejected():
    with pytest.raises(ValueError, match="beyond vocab_size 512"):
        UnderstandingExpert(UnderstandingExpert.Config(vocab_size=512))
