"""DataModule batches, device-side image conversion, collate padding, box cap."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch

from vlga.data.collate import collate_samples
from vlga.data.datamodule import NuScenesDataModule


@dataclass(frozen=True)
class TagWithCommand:
    """A picklable per-item transform: ``tag`` = (previous tag or command + 1) * scale."""

    scale: int = 1

    def __call__(self, item: dict) -> dict:
        return {**item, "tag": item.get("tag", item["command"] + 1) * self.scale}


@pytest.fixture(scope="module")
def datamodule(tiny_synth, tmp_path_factory):
    dm = NuScenesDataModule(
        root=str(tiny_synth),
        version="v1.0-mini",
        image_size=(28, 50),
        num_sweeps=1,
        batch_size=2,
        cache_dir=str(tmp_path_factory.mktemp("cache")),
        max_boxes=64,
    )
    dm.setup("fit")
    return dm


def test_batch_layout(datamodule):
    batch = next(iter(datamodule.val_dataloader()))
    assert batch["images"].dtype == torch.uint8 and batch["images"].shape == (2, 6, 3, 28, 50)
    assert batch["pointmap"].shape == (2, 6, 28, 50, 3) and batch["pointmap_valid"].dtype == torch.bool
    assert batch["intrinsics"].shape == (2, 6, 3, 3) and batch["cam_to_lidar"].shape == (2, 6, 4, 4)
    assert batch["ego_fut_traj"].shape == (2, 6, 2) and batch["ego_past_mask"].shape == (2, 4)
    assert batch["command"].shape == (2,) and batch["command"].dtype == torch.int64
    assert batch["ego_yaw_rate"].shape == (2,) and batch["occupancy"].shape == (2, 6, 200, 200)
    m = batch["gt_boxes"].shape[1]
    assert batch["gt_fut_boxes"].shape == (2, 6, m, 9) and batch["gt_boxes_mask"].shape == (2, m)
    assert len(batch["sample_token"]) == 2
    # The pointmap is zero exactly where invalid.
    assert not batch["pointmap"][~batch["pointmap_valid"]].any()
    images_u8 = batch["images"].clone()
    out = datamodule.on_after_batch_transfer(batch, 0)
    assert out["images"].dtype == torch.float32
    assert torch.allclose(out["images"] * 255.0, images_u8.float())


def test_batches_carry_each_scene_description(datamodule, tiny_synth):
    import json

    scenes = {r["token"]: r["description"] for r in json.loads((tiny_synth / "v1.0-mini" / "scene.json").read_text())}
    seen = set()
    for batch in datamodule.val_dataloader():
        assert batch["scene_description"] == [scenes[t] for t in batch["scene_token"]]
        seen.update(batch["scene_description"])
    assert seen and all(d.startswith("synthetic ") for d in seen)


def test_collate_pads_boxes_with_masks():
    def item(m):
        return {
            "gt_boxes": torch.ones(m, 9),
            "gt_labels": torch.full((m,), 3),
            "gt_instance": torch.arange(m),
            "gt_fut_boxes": torch.ones(6, m, 9),
            "gt_fut_boxes_mask": torch.ones(6, m, dtype=torch.bool),
            "command": torch.tensor(2),
            "sample_token": f"s{m}",
            "scene_token": "x",
        }

    batch = collate_samples([item(1), item(3)])
    assert batch["gt_boxes_mask"].tolist() == [[True, False, False], [True, True, True]]
    assert batch["gt_instance"].tolist() == [[0, -1, -1], [0, 1, 2]]
    assert batch["gt_boxes"][0, 1:].abs().sum() == 0 and not batch["gt_fut_boxes_mask"][0, :, 1:].any()
    assert batch["sample_token"] == ["s1", "s3"] and batch["command"].tolist() == [2, 2]


def small(tiny_synth, cache, **kwargs) -> NuScenesDataModule:
    """A DataModule over the tiny set at 14 x 25 px without earlier sweeps."""
    return NuScenesDataModule(
        root=str(tiny_synth), version="v1.0-mini", image_size=(14, 25), num_sweeps=0, cache_dir=str(cache),
        **kwargs,
    )


def test_max_boxes_keeps_the_nearest(tiny_synth, tmp_path):
    dm, full = small(tiny_synth, tmp_path, max_boxes=2), small(tiny_synth, tmp_path, max_boxes=1000)
    capped, every = dm._dataset("val")[2], full._dataset("val")[2]
    dist = torch.hypot(every["gt_boxes"][:, 0], every["gt_boxes"][:, 1])
    assert len(every["gt_boxes"]) > 2 and len(capped["gt_boxes"]) == 2
    assert set(capped["gt_instance"].tolist()) == set(every["gt_instance"][dist.argsort()[:2]].tolist())
    assert capped["gt_fut_boxes"].shape[1] == 2


def test_transforms_run_on_every_item_in_order_inside_workers(tiny_synth, tmp_path):
    dm = small(tiny_synth, tmp_path, batch_size=5, num_workers=1)
    dm.transforms += [TagWithCommand(), TagWithCommand(scale=10)]
    dm.setup("validate")
    batch = next(iter(dm.val_dataloader()))
    # The second transform sees the first's output: tag = 10 * (command + 1).
    assert torch.equal(batch["tag"], 10 * (batch["command"] + 1))
    assert "tag" not in next(iter(small(tiny_synth, tmp_path, batch_size=5).val_dataloader()))


def test_worker_loader_with_persistent_workers(tiny_synth, tmp_path):
    dm = small(tiny_synth, tmp_path, batch_size=5, num_workers=1, persistent_workers=True)
    dm.setup("validate")
    loader = dm.val_dataloader()
    assert loader.persistent_workers and loader.num_workers == 1
    tokens = [t for _ in range(2) for batch in loader for t in batch["sample_token"]]
    assert len(tokens) == 10 and tokens[:5] == tokens[5:]
    # The worker built the samples on the fly and cached them for the next epoch and run.
    assert len(list(tmp_path.rglob("*.safetensors"))) == 5


def test_processor_adds_prompt_tokens_inside_workers(tiny_synth, tmp_path):
    from vlga.text.processor import PromptProcessor
    from vlga.text.prompt import VIEW_TOKENS
    from vlga.text.tokenizer import demo_tokenizer

    processor = PromptProcessor(demo_tokenizer(), VIEW_TOKENS, factor=16)
    def module(**kwargs):
        return NuScenesDataModule(root=str(tiny_synth), version="v1.0-mini", image_size=(32, 48),
                                  num_sweeps=0, cache_dir=str(tmp_path), batch_size=3, **kwargs)

    dm = module(num_workers=1)
    dm.processor = processor
    dm.setup("validate")
    batch = next(iter(dm.val_dataloader()))
    plain = module()
    plain.setup("validate")
    expected = processor(next(iter(plain.val_dataloader())))
    for key in ("input_ids", "attention_mask", "visual_mask", "position_ids"):
        assert torch.equal(batch[key], expected[key]), key
    assert batch["visual_mask"].sum(1).tolist() == [6 * 2 * 3] * 3
