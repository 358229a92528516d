import pytest
import torch
from toy import toy

from vlga.experts.geometry import GeometryConfig, GeometryExpert
from vlga.mot import MoT


def geometry(**kw) -> GeometryExpert:
    return GeometryExpert(GeometryConfig(**kw))


def batch_for(expert, b=2):
    return expert.example_batch(b, torch.Generator().manual_seed(0))


def test_tokens_are_the_projected_unshuffled_backbone_grid():
    g = geometry(sees=[])
    batch = batch_for(g)
    seen = {}
    g.projector.register_forward_hook(lambda m, args, out: seen.update(inp=args[0]))
    stream = g.embed(batch, {})
    feats = g.backbone(batch["images"][:, None])[:, 0]  # (B, V, h, w, C)
    b, v, h, w, c = feats.shape
    manual = (
        feats.reshape(b, v, h // 2, 2, w // 2, 2, c)
        .permute(0, 1, 2, 4, 3, 5, 6)
        .reshape(b, v, h // 2, w // 2, 4 * c)
    )
    assert torch.allclose(seen["inp"], manual, atol=1e-5)
    assert stream.tokens.shape == (b, v * (h // 2) * (w // 2), g.config.hidden_size)
    assert stream.valid.all()


def test_unshuffle_one_keeps_every_patch():
    g = geometry(sees=[], unshuffle=1)
    batch = batch_for(g)
    ps = g.backbone.patch_size
    _, v, _, h_px, w_px = batch["images"].shape
    assert g.embed(batch, {}).tokens.shape[1] == v * (h_px // ps) * (w_px // ps)
    assert g.projector[0].in_features == g.backbone.feature_dim


def test_backbone_is_frozen_and_stays_in_eval():
    g = geometry(sees=[])
    g.train()
    assert not g.backbone.training and g.pointmap_decoder.training
    assert not any(p.requires_grad for p in g.backbone.parameters())
    assert g.frozen_parts == ("backbone",) and g.training_only_parts == ("pointmap_decoder",)


def test_runs_in_the_mot_after_u_and_p_and_trains_only_its_own_parts():
    g = geometry()
    u = toy("x", hidden=64, ffn=128)
    p = toy("y")  # a stand-in P stream: G reads its tokens, whatever they encode
    mot = MoT({"understanding": u, "perception": p, "geometry": g})
    batch = batch_for(g) | {"x": torch.randn(2, 5, 8), "y": torch.randn(2, 4, 8)}
    streams = {n: mot.experts[n].embed(batch, {}) for n in mot.names}
    out = mot(streams)
    reads = g.read(out.hidden["geometry"], streams["geometry"], batch)
    assert set(reads) == {"hidden"}  # the training-only decoder does not run for inference
    loss = g.loss(reads, streams["geometry"], batch)["pointmap"]
    assert torch.isfinite(loss)
    loss.backward()
    assert g.projector[0].weight.grad is not None and g.layers[0].mlp.up_proj.weight.grad is not None
    assert g.pointmap_decoder.head[0].weight.grad is not None
    assert all(q.grad is None for q in g.backbone.parameters())


def test_pointmap_is_decoded_only_when_requested():
    g = geometry(sees=[])
    batch = batch_for(g)
    calls = []
    g.pointmap_decoder.register_forward_hook(lambda *a: calls.append(1))
    stream = g.embed(batch, {})
    g.read(stream.tokens, stream, batch)
    assert calls == []
    out = g.read(stream.tokens, stream, batch | {"decode_pointmap": True})
    _, v, _, h_px, w_px = batch["images"].shape
    assert out["pointmap_xyz_m"].shape == (2, v, h_px, w_px, 3) and out["pointmap_conf_logit"].shape == (
        2,
        v,
        h_px,
        w_px,
    )
    assert calls == [1]


def test_supervision_stride_pools_targets_and_decodes_at_that_resolution():
    g = geometry(sees=[], supervision_stride=4)
    batch = batch_for(g)
    stream = g.embed(batch, {})
    out = g.read(stream.tokens, stream, batch | {"decode_pointmap": True})
    _, v, _, h_px, w_px = batch["images"].shape
    assert out["pointmap_conf_logit"].shape == (2, v, h_px // 4, w_px // 4)
    assert torch.isfinite(g.loss(out, stream, batch)["pointmap"])


def test_loss_uses_the_valid_and_depth_masks():
    g = geometry(sees=[])
    batch = batch_for(g, b=1)
    stream = g.embed(batch, {})
    out = g.read(stream.tokens, stream, batch | {"decode_pointmap": True})
    base = g.loss(out, stream, batch)["pointmap"]
    # Garbage behind the camera (negative depth) or at invalid pixels must not change the loss.
    poisoned = dict(batch)
    poisoned["pointmap"] = batch["pointmap"].clone()
    poisoned["pointmap"][~batch["pointmap_valid"]] = torch.tensor([1e4, 1e4, -5.0])
    assert torch.allclose(g.loss(out, stream, poisoned)["pointmap"], base)
    poisoned["pointmap_valid"] = torch.ones_like(batch["pointmap_valid"])
    assert torch.allclose(g.loss(out, stream, poisoned)["pointmap"], base)


def test_bad_images_name_the_key():
    g = geometry(sees=[])
    with pytest.raises(ValueError, match=r"batch\['images'\]"):
        g.embed({"images": torch.rand(1, 2, 3, 40, 64)}, {})
    with pytest.raises(ValueError, match=r"batch\['images'\]"):
        g.embed({"images": torch.zeros(1, 2, 3, 64, 64, dtype=torch.uint8)}, {})
