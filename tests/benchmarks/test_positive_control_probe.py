"""benchmarks/positive_control_probe.py: the debris targets read from the occupancy grids, the ridge probe."""

import importlib.util
from pathlib import Path

import numpy as np
import torch

from vlga.data.collate import collate_samples

PATH = Path(__file__).parents[2] / "benchmarks" / "positive_control_probe.py"
spec = importlib.util.spec_from_file_location("positive_control_probe", PATH)
probe_module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(probe_module)


def _cell(metres: float) -> int:
    """Grid index of a coordinate: the BEV grid spans -50 ... 50 m in 0.5 m cells."""
    return int((metres + 50.0) / 0.5)


def test_targets_read_the_debris_only_and_flag_a_constant_velocity_plan_that_hits_it():
    # Sample 0 drives at 5 m/s towards debris 10-11 m ahead across x 0-1.5 m; sample 1 stands before the same
    # debris; sample 2 drives towards a car (in UniAD's occupancy too, so not debris); the GT stands still.
    occupancy = torch.zeros(3, 6, 200, 200, dtype=torch.uint8)
    collision = torch.zeros_like(occupancy)
    collision[:2, :, _cell(10.0):_cell(11.0), _cell(0.0):_cell(1.5)] = 1
    occupancy[2, :, _cell(10.0):_cell(11.0), _cell(-1.0):_cell(1.0)] = 1
    collision[2] = occupancy[2]
    batch = {"occupancy": occupancy, "collision_occupancy": collision,
             "ego_velocity": torch.tensor([[0.0, 5.0], [0.0, 0.0], [0.0, 5.0]]),
             "ego_fut_traj": torch.zeros(3, 6, 2), "ego_fut_mask": torch.ones(3, 6, dtype=torch.bool)}
    t = probe_module.targets(batch)
    np.testing.assert_allclose(t["distance_m"][:2], [10.0, 10.0])
    np.testing.assert_allclose(t["lateral_m"][:2], [0.0, 0.0])
    assert np.isnan(t["distance_m"][2]) and np.isnan(t["lateral_m"][2])
    np.testing.assert_array_equal(t["hazard"], [1.0, 0.0, 0.0])


def test_ridge_probe_recovers_a_linear_target_and_not_noise():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 30))
    groups = np.repeat(np.arange(20), 10)
    y = x @ rng.normal(size=30)
    r2 = probe_module.probe(x[:150], y[:150], groups[:150], x[150:], y[150:], classify=False)
    assert r2 > 0.95
    noise = rng.normal(size=200)
    assert probe_module.probe(x[:150], noise[:150], groups[:150], x[150:], noise[150:], classify=False) < 0.2
    label = (y > 0).astype(float)
    assert probe_module.probe(x[:150], label[:150], groups[:150], x[150:], label[150:], classify=True) > 0.9


def test_status_brakes_reads_the_forward_acceleration_only():
    # LIDAR_TOP: +y is forward. Braking at 2.5 m/s^2, cruising, a hard left turn's lateral acceleration, a
    # slight slowing just above the threshold.
    batch = {"ego_accel": torch.tensor([[0.0, -2.5], [0.0, 0.0], [-3.0, 0.0], [0.0, -0.4]])}
    np.testing.assert_array_equal(probe_module.status_brakes(batch), [True, False, False, False])


def test_travel_is_the_path_length_from_the_origin():
    # 3 m forward, then 4 m right: 7 m of path, though the last waypoint is 5 m from the origin.
    traj = torch.tensor([[[0.0, 3.0], [4.0, 3.0]], [[0.0, 0.0], [0.0, 0.0]]])
    np.testing.assert_allclose(probe_module.travel_m(traj).numpy(), [7.0, 0.0])


def _sample(speed_mps: float, travel_m: float, full: bool = True) -> dict:
    # 6 waypoints at 0.5 s straight ahead (+y), evenly spaced to ``travel_m``.
    fut = torch.zeros(6, 2)
    fut[:, 1] = torch.linspace(travel_m / 6, travel_m, 6)
    mask = torch.ones(6, dtype=torch.bool)
    if not full:
        mask[-1] = False
    return {"gt_boxes": torch.zeros(0, 9), "ego_velocity": torch.tensor([0.0, speed_mps]),
            "ego_fut_traj": fut, "ego_fut_mask": mask}


def test_drive_on_keeps_moving_samples_with_their_whole_future_that_keep_their_speed():
    # Constant velocity at 5 m/s covers 15 m in 3 s: keep 14.5 m (97 %), drop 12 m (80 %: slows), a standing
    # sample, and one whose future is cut at the scene's end.
    dataset = [_sample(5.0, 14.5), _sample(5.0, 12.0), _sample(0.0, 0.0), _sample(5.0, 15.0, full=False)]
    np.testing.assert_array_equal(probe_module.drives_on(collate_samples(dataset)), [True, False, False, False])
