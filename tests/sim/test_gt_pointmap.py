"""The privileged GT pointmap an oracle policy drives with: at a route's first tick it is the dataset's pointmap
of the scene's first keyframe; later sweeps are cast at 10 Hz and merged into the current LIDAR_TOP frame; an
agent whose policy does not read it never casts a ray, and an oracle without the simulator's world is refused."""

from itertools import pairwise

import numpy as np
import pytest
import torch

from vlga.closed_loop.agent import VLGAAgent
from vlga.closed_loop.config import AgentConfig
from vlga.closed_loop.control import make_control
from vlga.closed_loop.observation import rig_calibration
from vlga.closed_loop.rigs import RIGS
from vlga.config import ConfigError
from vlga.data.geometry import transform_points
from vlga.data.nuscenes_source import NuScenesSource
from vlga.data.pointmap import densify_pointmap
from vlga.data.sample import SampleBuilder, SampleConfig
from vlga.data.synth.lidar import SynthLidar
from vlga.data.synth.rig import CAMERA_MOUNTS, lidar_to_ego
from vlga.data.synth.writer import SynthConfig, generate, pose_matrix
from vlga.data.tables import NuScenesTables
from vlga.sim.drive import AgentSpec, run_route
from vlga.sim.gt_pointmap import GroundTruthPointmap
from vlga.sim.routes import make_route
from vlga.sim.world import SimWorld

HW = (28, 50)


class Recording:
    """A planner that keeps every batch; ``reads_gt_pointmap`` as an oracle's policy or not."""

    def __init__(self, reads_gt_pointmap):
        self.reads_gt_pointmap = reads_gt_pointmap
        self.batches = []

    def plan(self, batch, ego_status_source):
        self.batches.append(batch)
        return torch.zeros(1, 6, 2)


def recording_agents(oracle, sweeps=4, rig="synth"):
    """A factory of VLGAAgents over a :class:`Recording` planner, and the list of the agents it built."""
    agents = []

    class RecordingAgent(VLGAAgent):
        def setup(self, path_to_conf_file):
            self.configure(AgentConfig(checkpoint="", rig=rig, image_size=HW, jpeg_quality=90, device="cpu",
                                       dtype="float32", gt_pointmap_sweeps=sweeps))

        def _load_planner(self):
            self.recording = Recording(oracle)  # destroy() lets the planner go
            return self.recording

    def factory(host, port):
        agents.append(RecordingAgent(host, port))
        return agents[-1]

    return factory, agents


def test_route_start_pointmap_is_the_datasets_first_keyframe(tmp_path, monkeypatch):
    # The dataset's cameras fire up to 25 ms off the LiDAR (the ego moves between), the closed loop's renderer
    # draws every camera at the tick's pose; with the offsets at zero every camera of the two is the same.
    for name, (yaw, xyz, _) in list(CAMERA_MOUNTS.items()):
        monkeypatch.setitem(CAMERA_MOUNTS, name, (yaw, xyz, 0.0))
    # 3 sweeps before the first keyframe, 4 asked for: the dataset has 3 there, so must the closed loop.
    config = SynthConfig(num_scenes=2, keyframes_per_scene=2, val_scenes=1, image_hw=(56, 100), lidar_beams=6,
                         lidar_azimuths=90, pre_sweeps=3)
    root = generate(tmp_path / "synth", config)
    factory, agents = recording_agents(oracle=True, sweeps=4)
    run_route(0, make_route(0, config.seed, config.keyframes_per_scene, config), AgentSpec("rec", factory, ""),
              max_ticks=1)
    batch = agents[0].recording.batches[0]

    tables = NuScenesTables(root, "v1.0-mini")
    sample = tables.scene_samples(tables.split_scenes("all")[0])[0]
    source = NuScenesSource(tables, SampleConfig(image_hw=HW, num_sweeps=4))
    arrays = SampleBuilder(source, HW).build(sample["token"]).arrays
    offsets = arrays["pointmap_offsets"]
    assert len(offsets) == 7 and offsets[-1] > 200  # six cameras, every one with points
    for v, (lo, hi) in enumerate(pairwise(offsets)):
        expected, valid = densify_pointmap(arrays["pointmap_index"][lo:hi], arrays["pointmap_xyz"][lo:hi], HW)
        np.testing.assert_array_equal(batch["pointmap_valid"][0, v].numpy(), valid)
        # The dataset's poses pass through its tables' quaternions: ~1e-15 m apart, which can move a float32
        # coordinate by one ulp (under 8e-6 m within the 70 m range).
        np.testing.assert_allclose(batch["pointmap"][0, v].numpy(), expected, rtol=0, atol=1e-5)


def test_sweeps_at_10_hz_are_merged_into_the_current_lidar_frame():
    world = SimWorld(make_route(0, 0, 3))
    ks, cam_to_lidar = rig_calibration(HW, RIGS["synth"])
    gt = GroundTruthPointmap(world, ks, cam_to_lidar, HW, num_sweeps=2)
    cast_times = []
    for _ in range(4):  # t = 0, 0.05, 0.1, 0.15 s
        cloud = gt.points()
        lidar_to_world = pose_matrix(world.ego.xy, world.ego.yaw_rad) @ lidar_to_ego()
        times = [t for *_, t in gt.sweeps]
        if times[-1] == world.time_s:  # cast now, from where the ego is now
            np.testing.assert_allclose(gt.sweeps[-1][0], lidar_to_world, atol=1e-12)
        # Each sweep to the world through its own pose is where the cloud in the current frame lies.
        in_world = np.concatenate([transform_points(pose, xyz) for pose, xyz, _ in reversed(gt.sweeps)])
        np.testing.assert_allclose(transform_points(lidar_to_world, cloud), in_world, atol=1e-9)
        cast_times.append(times)
        world.tick(make_control(-0.5, 0.8, 0.0), 0.05)
    np.testing.assert_allclose(cast_times, [[-0.2, -0.1, 0.0]] * 2 + [[-0.1, 0.0, 0.1]] * 2, atol=1e-9)
    assert abs(world.ego.yaw_rad - world.route.heading_rad[0]) > 1e-3  # the frames did turn and move


def test_only_an_oracle_policy_casts_rays(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("a ray was cast")

    monkeypatch.setattr(SynthLidar, "sweep", forbidden)
    route = make_route(0, 0, 3)
    factory, agents = recording_agents(oracle=False)
    record, _, _ = run_route(0, route, AgentSpec("rec", factory, ""), max_ticks=3)
    assert record["meta"]["ticks"] == 3 and not record["status"].endswith("crashed")
    assert agents[0].gt_pointmap is None and agents[0].privileged is None and record["meta"]["privileged"] is None
    assert len(agents[0].recording.batches) == 3 and not any("pointmap" in b for b in agents[0].recording.batches)
    assert "gt lidar" not in agents[0].time_split()
    factory, _ = recording_agents(oracle=True)
    with pytest.raises(AssertionError, match="a ray was cast"):  # the same patch does catch an oracle's casts
        run_route(0, route, AgentSpec("rec", factory, ""), max_ticks=3)


def test_an_oracle_without_the_simulators_world_is_refused():
    factory, _ = recording_agents(oracle=True)
    agent = factory("localhost", 2000)
    agent.setup("")
    with pytest.raises(RuntimeError, match="reads the GT pointmap .* only vlga drive's embedded simulator"):
        agent.run_step({}, 0.0)
    factory, _ = recording_agents(oracle=True, rig="bench2drive")
    with pytest.raises(ConfigError, match="rig: 'bench2drive', but the policy reads the GT pointmap"):
        factory("localhost", 2000).setup("")
