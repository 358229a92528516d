"""benchmarks/positive_control_probe.py: the debris targets read from the occupancy grids, the ridge probe."""

import importlib.util
from pathlib import Path

import numpy as np
import torch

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
