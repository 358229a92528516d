"""Every registered geometry backbone, built-in or plugin, honours the GeometryBackbone contract: its interface
and presets, per-patch features of the declared shape, a gradient for every trainable parameter, a state-dict
round trip through ``from_file``, and a geometry expert that reads it. Built at the ``tiny`` preset where
the backbone has one (DVGT-2's defaults are the published 1.2 B-parameter model), else at its defaults."""

import dataclasses

import pytest
import torch
from safetensors.torch import save_file

from plugin_fixture import activate, registered
from vlga import backbones, experts
from vlga.backbones import BackboneSpec, GeometryBackbone
from vlga.config import from_dict

NAMES = registered("vlga.backbones", backbones.available())


@pytest.fixture(params=NAMES)
def name(request):
    """A registered backbone's name, plug-ins included."""
    return activate(request, "vlga.backbones")


def small_spec(name: str) -> BackboneSpec:
    return BackboneSpec(name, {"preset": "tiny"} if "tiny" in backbones.get(name).presets else {})


def build(name: str, seed: int = 0) -> GeometryBackbone:
    torch.manual_seed(seed)
    return backbones.build(small_spec(name)).eval()


def test_declares_the_interface_and_every_preset_builds(name):
    cls = backbones.get(name)
    assert issubclass(cls, GeometryBackbone) and dataclasses.is_dataclass(cls.Config)
    for preset, block in cls.presets.items():
        with torch.device("meta"):  # architecture only: the published sizes cost no memory
            model = cls(from_dict(cls.Config, block, f"{name} preset {preset}"))
        assert model.patch_size > 0 and model.feature_dim > 0, preset


def test_features_have_the_declared_shape(name):
    model = build(name)
    images = model.example_images(2, torch.Generator().manual_seed(0))
    b, v, _, h, w = images.shape
    with torch.no_grad():
        features = model(images)
    assert features.shape == (b, v, h // model.patch_size, w // model.patch_size, model.feature_dim)
    assert torch.isfinite(features).all()


def test_every_trainable_parameter_gets_a_gradient(name):
    model = build(name).train()
    images = model.example_images(2, torch.Generator().manual_seed(1)).requires_grad_()
    model(images).square().mean().backward()
    starved = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert not starved, f"{name}: trainable parameters without a gradient: {starved[:5]}"
    assert images.grad.abs().sum() > 0  # the features depend on the pixels


def test_state_dict_round_trips_through_from_file(name, tmp_path):
    source, spec = build(name, seed=0), small_spec(name)
    path = tmp_path / f"{name}.safetensors"
    save_file({k: v.contiguous() for k, v in source.state_dict().items()}, str(path))
    loaded = backbones.build(BackboneSpec(spec.type, spec.config, str(path))).eval()
    images = source.example_images(1, torch.Generator().manual_seed(2))
    with torch.no_grad():
        torch.testing.assert_close(loaded(images), source(images), rtol=0, atol=0)
    assert build(name, seed=1).state_dict().keys() == loaded.state_dict().keys()


def test_geometry_expert_reads_it_frozen(name):
    spec = small_spec(name)
    expert = experts.build("geometry", "geometry", {"sees": [], "backbone": dataclasses.asdict(spec)})
    assert not any(p.requires_grad for p in expert.backbone.parameters())
    batch = expert.example_batch(2, torch.Generator().manual_seed(3))
    stream = expert.embed(batch, {})
    v, h, w = batch["images"].shape[1], *batch["images"].shape[-2:]
    assert stream.tokens.shape[1] == v * (h // expert.stride_px) * (w // expert.stride_px)
