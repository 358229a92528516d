"""Bench2Drive behind the shared DataModule: batches in the common format."""

import json

import torch

from vlga.data.bench2drive.datamodule import Bench2DriveDataModule
from vlga.data.bench2drive.synth import LEAD_CAR_ID, SynthRoute, write_synth_route


def test_batches_from_a_generated_route(tmp_path):
    route = SynthRoute(speed_mps=4.0, image_hw=(36, 64))
    write_synth_route(tmp_path, route)
    (tmp_path / "splits.json").write_text(json.dumps({"train": [route.name], "val": [route.name]}))
    dm = Bench2DriveDataModule(root=str(tmp_path), image_size=(32, 64), sample_stride=5, batch_size=2)
    dm.setup("fit")
    batch = dm.on_after_batch_transfer(next(iter(dm.train_dataloader())), 0)
    assert batch["images"].dtype == torch.float32 and batch["images"].shape[1:] == (6, 3, 32, 64)
    assert batch["ego_fut_traj"].shape == (2, 6, 2) and batch["occupancy"].shape == (2, 6, 200, 200)
    # What UniDriveVLA's Bench2Drive ego status reads beyond the common keys reaches the batch.
    assert batch["ego_angular_velocity"].shape == (2, 3) and batch["ego_last_steer"].shape == (2,)


def test_batches_of_samples_with_different_agent_counts(tmp_path):
    # At 8 m/s the pedestrian (8 m ahead, 3 m right of the start) is 8.9 m from the LiDAR at frame 0 and
    # 12 m behind it at frame 30, beyond an 11 m range; the lead car stays 10.39 m ahead throughout.
    route = SynthRoute(speed_mps=8.0, num_frames=31)
    write_synth_route(tmp_path, route)
    (tmp_path / "splits.json").write_text(json.dumps({"train": [route.name], "val": [route.name]}))
    dm = Bench2DriveDataModule(root=str(tmp_path), image_size=(18, 32), sample_stride=30, batch_size=2,
                               max_box_distance_m=11.0)
    dm.setup("validate")
    batch = next(iter(dm.val_dataloader()))
    assert batch["sample_token"] == [f"{route.name}/00000", f"{route.name}/00030"]
    assert batch["gt_boxes_mask"].tolist() == [[True, True], [True, False]]
    assert batch["gt_instance"][1].tolist() == [LEAD_CAR_ID, -1]
