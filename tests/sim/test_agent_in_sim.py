"""VLGAAgent in the simulator sees what the demo data shows: at a scene's first tick its model input for the
front camera (zero time offset) is the dataset's image, intrinsics and extrinsics."""

import numpy as np
import torch

from vlga.closed_loop.agent import VLGAAgent
from vlga.closed_loop.config import AgentConfig
from vlga.conventions.rig import CAMERAS, LIDAR
from vlga.data.geometry import invert_pose
from vlga.data.images import load_image, scale_intrinsics
from vlga.data.synth.writer import SynthConfig, generate
from vlga.data.tables import NuScenesTables
from vlga.sim.drive import AgentSpec, run_route
from vlga.sim.routes import make_route


class Recording:
    def __init__(self):
        self.batches = []

    def plan(self, batch, ego_status_source):
        self.batches.append(batch)
        return torch.zeros(1, 6, 2)


class RecordingAgent(VLGAAgent):
    def setup(self, path_to_conf_file):
        self.configure(AgentConfig(checkpoint="", rig="synth", image_size=(96, 192), jpeg_quality=90, device="cpu",
                                   dtype="float32"))

    def _load_planner(self):
        self.recording = Recording()
        return self.recording


def test_first_tick_front_camera_is_the_dataset_sample(tmp_path):
    config = SynthConfig(num_scenes=2, keyframes_per_scene=2, val_scenes=1, lidar_beams=2, lidar_azimuths=8,
                         pre_sweeps=0)
    root = generate(tmp_path / "synth", config)
    agents = []

    def factory(host, port):
        agents.append(RecordingAgent(host, port))
        return agents[-1]

    run_route(0, make_route(0, config.seed, config.keyframes_per_scene), AgentSpec("rec", factory, ""), max_ticks=1)
    batch = agents[0].recording.batches[0]

    tables = NuScenesTables(root, "v1.0-mini")
    sample = tables.scene_samples(tables.split_scenes("all")[0])[0]
    front = tables.keyframe_data(sample, "CAM_FRONT")
    v = CAMERAS.index("CAM_FRONT")
    expected = load_image(tables.path(front), config.image_hw, (96, 192))
    np.testing.assert_array_equal(batch["images"][0, v].numpy(), expected)
    k = scale_intrinsics(tables.intrinsics(front), config.image_hw, (96, 192))
    np.testing.assert_allclose(batch["intrinsics"][0, v].numpy(), k, rtol=1e-6)
    lidar = tables.frame(tables.keyframe_data(sample, LIDAR)).sensor_to_global
    cam_to_lidar = invert_pose(lidar) @ tables.frame(front).sensor_to_global
    np.testing.assert_allclose(batch["cam_to_lidar"][0, v].numpy(), cam_to_lidar, atol=1e-5)
