"""Agent rigs: the synthetic rig gives the model exactly the calibration the demo data was written with."""

import numpy as np

from vlga.closed_loop.observation import rig_calibration
from vlga.closed_loop.rigs import RIGS
from vlga.closed_loop.sensors import sensor_specs
from vlga.conventions.rig import CAMERAS
from vlga.data.synth.rig import cameras, lidar_to_ego
from vlga.data.synth.writer import SynthConfig


def test_synth_rig_calibration_equals_the_synthetic_sensor_rig():
    hw = SynthConfig().image_hw
    ks, cam_to_lidar = rig_calibration(hw, RIGS["synth"])
    expected = {cam.channel: cam for cam in cameras(hw)}
    ego_to_lidar = np.linalg.inv(lidar_to_ego())
    for v, name in enumerate(CAMERAS):
        np.testing.assert_allclose(cam_to_lidar[v], ego_to_lidar @ expected[name].cam_to_ego, atol=1e-6)
        np.testing.assert_allclose(ks[v], expected[name].k, rtol=1e-6)


def test_sensor_specs_follow_the_rig():
    specs = {s["id"]: s for s in sensor_specs(RIGS["synth"])}
    assert (specs["CAM_FRONT_LEFT"]["yaw"], specs["CAM_FRONT_LEFT"]["y"]) == (-55.0, -0.5)  # left = CARLA -y
    assert (specs["CAM_BACK"]["width"], specs["CAM_BACK"]["height"]) == SynthConfig().image_hw[::-1]
    assert [specs["GPS"][k] for k in "xyz"] == [0.94, 0.0, 1.84]  # GNSS at the LiDAR origin
    without = sensor_specs(RIGS["bench2drive"], cameras=False)
    assert {s["type"] for s in without} == {"sensor.other.imu", "sensor.other.gnss", "sensor.speedometer"}
