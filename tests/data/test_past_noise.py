"""Train-time GNSS noise on the past trajectory: only where asked, with the statistics of the past an agent
builds from the simulator's noisy GNSS, in the LIDAR frame and in metres."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from vlga.data.datamodule import NuScenesDataModule
from vlga.data.past_noise import PastGnssNoise

SIGMA_DEG = 5e-6
# Independent of the code: 5e-6 deg of arc on CARLA's 6378137 m sphere, and the east axis scaled by cos(42 N).
NORTH_M = SIGMA_DEG * math.pi / 180.0 * 6378137.0
EAST_M = NORTH_M * math.cos(42.0 * math.pi / 180.0)


def _item() -> dict:
    return {"ego_past_traj": torch.tensor([[0.0, 0.0], [0.1, -7.5], [0.05, -5.0], [0.0, -2.5]]),
            "ego_past_mask": torch.tensor([False, True, True, True]),
            "ego_fut_traj": torch.arange(12.0).reshape(6, 2), "command": torch.tensor(2)}


def _errors(transform: PastGnssNoise, n: int) -> np.ndarray:
    item = _item()
    past = item["ego_past_traj"]
    return np.stack([(transform(item)["ego_past_traj"] - past).double().numpy() for _ in range(n)])


def test_noise_only_on_valid_past_waypoints_and_nothing_else():
    item = _item()
    out = PastGnssNoise(SIGMA_DEG)(item)
    assert out["ego_past_traj"].dtype == torch.float32 and out["ego_past_traj"].shape == (4, 2)
    assert torch.equal(out["ego_past_traj"][0], item["ego_past_traj"][0])  # masked: stays as it was
    assert (out["ego_past_traj"][1:] != item["ego_past_traj"][1:]).all()
    for key in ("ego_past_mask", "ego_fut_traj", "command"):
        assert torch.equal(out[key], item[key])
    assert torch.equal(item["ego_past_traj"], _item()["ego_past_traj"])  # the input item is not modified


def test_noise_has_the_statistics_of_differenced_gnss_fixes_in_metres():
    err = _errors(PastGnssNoise(SIGMA_DEG, seed=1), 2000)[:, 1:]  # (N, 3 valid waypoints, 2)
    # Each waypoint is its fix minus the current fix, at a heading the sample does not know: per axis
    # variance sigma_n^2 + sigma_e^2, and the current fix's share, half of that, between two waypoints.
    per_axis = NORTH_M ** 2 + EAST_M ** 2
    flat = err.reshape(len(err), -1)
    cov = np.cov(flat, rowvar=False)  # (6, 6): waypoint-major, then x, y
    # Tolerances: 4 standard errors of a 2000-draw (co)variance estimate.
    np.testing.assert_allclose(np.diag(cov), per_axis, rtol=0.13)
    for i in range(3):
        for j in range(3):
            block = cov[2 * i:2 * i + 2, 2 * j:2 * j + 2]
            expected = per_axis if i == j else per_axis / 2
            np.testing.assert_allclose(np.diag(block), expected, rtol=0.2)
            assert abs(block[0, 1]) < 0.1 * per_axis  # x and y uncorrelated at a uniform heading
    assert np.abs(flat.mean(axis=0)).max() < 4 * math.sqrt(per_axis / len(err))


def test_noise_matches_the_past_the_agent_builds_from_the_simulators_gnss():
    # The same quantity from the other side: a stopped ego in `vlga.sim`, its noisy GNSS read by the agent's
    # own geo-reference and frame change. At a fixed heading only the covariance's trace is heading-free.
    from vlga.closed_loop.geo import GeoReference, world_to_vlga
    from vlga.closed_loop.rigs import RIGS
    from vlga.closed_loop.sensors import sensor_specs
    from vlga.sim.carla_world import GEO_REFERENCE
    from vlga.sim.routes import make_route
    from vlga.sim.sensors import SensorSuite
    from vlga.sim.world import SimWorld

    world = SimWorld(make_route(0, seed=0, keyframes=20))
    boxes = world.agent_boxes()
    world.agent_boxes = lambda t_s=None: boxes  # held still
    suite = SensorSuite(sensor_specs(RIGS["synth"], cameras=False), seed=2)
    gnss = next(s for s in suite.sensors if s.type == "sensor.other.gnss")
    geo = GeoReference.from_pair(0.0, 0.0, *GEO_REFERENCE.to_gnss(0.0, 0.0))
    n = 2000
    fixes = np.stack([geo.to_xy(*suite.read_one(gnss, world)[:2]) for _ in range(2 * n)])
    truth = geo.to_xy(*SensorSuite(sensor_specs(RIGS["synth"], cameras=False), 0.0).read_one(gnss, world)[:2])
    sim = np.stack([world_to_vlga(fixes[2 * k], fixes[2 * k + 1], 0.4) - world_to_vlga(truth, truth, 0.4)
                    for k in range(n)])
    ours = _errors(PastGnssNoise(SIGMA_DEG, seed=3), n)[:, 1]
    # 4 standard errors of the ratio of two 2000-draw trace estimates; a missing difference (half the trace) or
    # an isotropic 0.557 m (+29 %) is outside.
    np.testing.assert_allclose(np.trace(np.cov(ours, rowvar=False)), np.trace(np.cov(sim, rowvar=False)),
                               rtol=0.15)


def test_noise_is_deterministic_per_seed():
    a, b = (_errors(PastGnssNoise(SIGMA_DEG, seed=5), 3) for _ in range(2))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, _errors(PastGnssNoise(SIGMA_DEG, seed=6), 3))
    with pytest.raises(ValueError, match="std_deg"):
        PastGnssNoise(0.0)


def test_datamodule_option_noises_the_train_loader_only(tiny_synth, tmp_path):
    def first_batch(loader_name: str, **kwargs) -> dict:
        dm = NuScenesDataModule(root=str(tiny_synth), version="v1.0-mini", image_size=(14, 25), num_sweeps=0,
                                cache_dir=str(tmp_path), batch_size=2, **kwargs)
        dm.setup("fit")
        return next(iter(getattr(dm, loader_name)()))

    exact = first_batch("train_dataloader")
    noisy = first_batch("train_dataloader", past_gnss_noise_deg=SIGMA_DEG)
    assert exact["sample_token"] == noisy["sample_token"]
    mask = exact["ego_past_mask"]
    assert mask.any() and (exact["ego_past_traj"][mask] != noisy["ego_past_traj"][mask]).all()
    assert torch.equal(exact["ego_past_traj"][~mask], noisy["ego_past_traj"][~mask])
    assert torch.equal(exact["ego_fut_traj"], noisy["ego_fut_traj"])
    val_exact = first_batch("val_dataloader")
    val_noisy = first_batch("val_dataloader", past_gnss_noise_deg=SIGMA_DEG)
    assert torch.equal(val_exact["ego_past_traj"], val_noisy["ego_past_traj"])
    with pytest.raises(ValueError, match="past_gnss_noise_deg"):
        NuScenesDataModule(root=str(tiny_synth), past_gnss_noise_deg=-1.0)
