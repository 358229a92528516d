"""benchmarks/pointmap_error.py: per-pixel errors, the mean-GT baseline, where the data block comes from."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch

from vlga.config import ConfigError
from vlga.heads.pointmap_loss import pointmap_loss
from vlga.policy import ExpertSpec, PolicyConfig, VLGAPolicy

PATH = Path(__file__).parents[2] / "benchmarks" / "pointmap_error.py"
spec = importlib.util.spec_from_file_location("pointmap_error", PATH)
pointmap_error = importlib.util.module_from_spec(spec)
spec.loader.exec_module(pointmap_error)


def test_pixel_errors_count_valid_pixels_only_and_match_numpy():
    rng = np.random.default_rng(0)
    gt = rng.uniform(-30.0, 30.0, size=(2, 3, 4, 5, 3)).astype(np.float32)
    valid = rng.random((2, 3, 4, 5)) > 0.4
    pred = gt + rng.normal(size=gt.shape).astype(np.float32)
    pred[~valid] = 1e6  # garbage where the GT is invalid must not count
    gt_t, valid_t = torch.from_numpy(gt), torch.from_numpy(valid)
    err, rel = pointmap_error.pixel_errors(torch.from_numpy(pred), gt_t, valid_t)
    expected = np.linalg.norm(pred - gt, axis=-1)[valid]
    np.testing.assert_allclose(err.numpy(), expected, rtol=1e-5)
    np.testing.assert_allclose(rel.numpy(), expected / np.linalg.norm(gt, axis=-1)[valid], rtol=1e-5)

    perfect, _ = pointmap_error.pixel_errors(gt_t, gt_t, valid_t)
    assert perfect.shape == (valid.sum(),) and float(perfect.abs().max()) == 0.0
    # A known offset of (3, 4, 0) m is 5 m at every valid pixel.
    offset, _ = pointmap_error.pixel_errors(gt_t + torch.tensor([3.0, 4.0, 0.0]), gt_t, valid_t)
    np.testing.assert_allclose(offset.numpy(), 5.0, rtol=1e-5)


def test_mean_gt_baseline_by_hand_on_three_samples():
    # One camera, 1 x 2 pixels. Pixel 0 is valid in all three samples at z = 10, 12, 14 m: mean 12, errors
    # 2, 0, 2. Pixel 1 is valid in samples 0 and 2 at x = 1 and 3 m (mean 2, errors 1, 1); sample 1 holds
    # garbage there, which must neither enter the mean nor be scored.
    gt = torch.zeros(3, 1, 1, 2, 3)
    gt[:, 0, 0, 0, 2] = torch.tensor([10.0, 12.0, 14.0])
    gt[:, 0, 0, 1] = torch.tensor([[1.0, 0.0, 0.0], [100.0, 100.0, 100.0], [3.0, 0.0, 0.0]])
    valid = torch.tensor([[True, True], [True, False], [True, True]]).reshape(3, 1, 1, 2)
    mean = pointmap_error.mean_gt(gt, valid)
    torch.testing.assert_close(mean, torch.tensor([[[[0.0, 0.0, 12.0], [2.0, 0.0, 0.0]]]]))
    err, rel = pointmap_error.pixel_errors(mean.expand_as(gt), gt, valid)
    # Scored in (sample, camera, row, column) order: s0 p0, s0 p1, s1 p0, s2 p0, s2 p1.
    torch.testing.assert_close(err, torch.tensor([2.0, 1.0, 0.0, 2.0, 1.0]))
    torch.testing.assert_close(rel, torch.tensor([2.0 / 10.0, 1.0, 0.0, 2.0 / 14.0, 1.0 / 3.0]))


def test_off_ground_keeps_points_above_the_road_in_the_order_of_the_errors():
    # LIDAR_TOP sits 1.84 m above the road: z = -1.84 is road, -1.60 (0.24 m up) still counts as road,
    # -1.0 is an obstacle; the invalid pixel (an obstacle's height, but invalid) is not scored at all.
    gt = torch.tensor([[-1.0, 5.0, -1.84], [0.0, 8.0, -1.0], [2.0, 4.0, -1.60], [0.0, 3.0, 0.0]])
    valid = torch.tensor([True, True, True, False])
    assert pointmap_error.off_ground(gt, valid).tolist() == [False, True, False]


def test_data_block_of_an_overlay_a_stage_config_and_a_run_config(tmp_path):
    (tmp_path / "overlay.yaml").write_text("data:\n  synth: {num_scenes: 4}\n")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "set.yaml").write_text("image_size: [32, 64]\n")
    (tmp_path / "stage.yaml").write_text("model: {}\ndata: data/set.yaml\n")
    (tmp_path / "config.yaml").write_text(
        "data:\n  class_path: vlga.data.datamodule.NuScenesDataModule\n  init_args: {batch_size: 3}\n")
    (tmp_path / "no_data.yaml").write_text("model: {}\n")
    assert pointmap_error.data_block(tmp_path / "overlay.yaml") == {"synth": {"num_scenes": 4}}
    assert pointmap_error.data_block(tmp_path / "stage.yaml") == {"image_size": [32, 64]}
    assert pointmap_error.data_block(tmp_path / "config.yaml") == {"batch_size": 3}
    assert pointmap_error.data_block(tmp_path / "no_data.yaml") == {}  # the demo set


def test_an_unknown_data_argument_names_the_file(tmp_path):
    (tmp_path / "bad.yaml").write_text("data: {imag_size: [32, 64]}\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: data: .*imag_size"):
        pointmap_error.data_module(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("data: [1, 2]\n")
    with pytest.raises(ConfigError, match=r"list\.yaml: data must be a mapping"):
        pointmap_error.data_block(tmp_path / "list.yaml")


def test_decode_is_the_pointmap_the_training_loss_scores():
    # A policy of G alone (random weights); the loss recomputed from the benchmark's decoded pointmap and
    # targets must equal the training entry's, or the benchmark measures another pointmap than L_pmap's.
    small = {"sees": [], "hidden_size": 32, "intermediate_size": 64, "num_layers": 1,
             "decoder": {"num_layers": 1, "num_heads": 2, "head_hidden_size": 32}}
    policy = VLGAPolicy(PolicyConfig(experts={"geometry": ExpertSpec("geometry", small)}, planner="")).eval()
    geometry = policy.experts["geometry"]
    batch = geometry.example_batch(2, torch.Generator().manual_seed(0))
    with torch.no_grad():
        _, parts = policy.losses(batch, {"geometry.pointmap": 1.0})
    pred = pointmap_error.decode(policy, batch)
    gt_m, valid = geometry.pointmap_targets(batch)
    recomputed = pointmap_loss(pred["pointmap_xyz_m"], pred["pointmap_conf_logit"], gt_m, valid,
                               geometry.config.b_floor_m)
    torch.testing.assert_close(recomputed, parts["geometry.pointmap"])
