"""Converted UniDriveVLA weights see the past UniDriveVLA's own loading code gives them.

The golden below is an independent transcription of UniDriveVLA's nuScenes path (xiaomi-research/unidrivevla,
under nuScenes/): ``tools/data_converter/vad_nuscenes_converter.py`` (``_fill_trainval_infos``, its "ego
history traj" block, with ``get_global_sensor_pose``) writes ``gt_ego_his_trajs``;
``projects/mmdet3d_plugin/datasets/pipelines/loading.py`` (``LoadAnnotations3D_E2E._load_hist_traj``,
``hist_steps=4``, ``use_cumsum=True``) turns it into ``hist_traj``, which
``projects/mmdet3d_plugin/unidrivevla/dense_heads/qwenvl3_vla_planning_head.py`` flattens into its
history encoder and prints into the prompt (``_build_driving_batch``). It reads the raw tables of a scene
the project's synth writer made, so every keyframe of a 5-keyframe scene is covered, the scene-start ones
UniDriveVLA back-extrapolates too.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.sample import SampleConfig
from vlga.data.tables import NuScenesTables
from vlga.experts.understanding import UnderstandingConfig, UnderstandingExpert
from vlga.experts.action import ActionConfig, ActionExpert
from vlga.text.prompt import COMMAND_TEXT, USER_PROMPT

VERSION = "v1.0-mini"
#: The batch keys the past is built from (docs/batch_format.md), stacked as the collate does.
EGO_KEYS = ("ego_past_traj", "ego_past_mask", "ego_fut_traj", "ego_fut_mask", "command")


def rotation(q) -> np.ndarray:
    """(w, x, y, z) -> 3x3, as pyquaternion's ``Quaternion(q).rotation_matrix`` (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def transform(translation, q) -> np.ndarray:
    """nuscenes.utils.geometry_utils.transform_matrix(translation, Quaternion(q), inverse=False)."""
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation(q), translation
    return m


class Devkit:
    """The few NuScenes devkit look-ups the converter makes, over the JSON tables."""

    def __init__(self, root):
        self.tables = {}
        for name in ("sample", "sample_data", "ego_pose", "calibrated_sensor", "sensor"):
            rows = json.loads((root / VERSION / f"{name}.json").read_text())
            self.tables[name] = {r["token"]: r for r in rows}
        self.lidar_keyframe = {}  # the devkit's sample['data']['LIDAR_TOP']
        for sd in self.tables["sample_data"].values():
            cs = self.tables["calibrated_sensor"][sd["calibrated_sensor_token"]]
            if sd["is_key_frame"] and self.tables["sensor"][cs["sensor_token"]]["channel"] == "LIDAR_TOP":
                self.lidar_keyframe[sd["sample_token"]] = sd

    def get(self, table, token):
        return self.tables[table][token]

    def global_sensor_pose(self, sample) -> np.ndarray:
        """get_global_sensor_pose(rec, nusc, inverse=False): global_from_ego @ ego_from_sensor, LIDAR_TOP."""
        sd = self.lidar_keyframe[sample["token"]]
        ep = self.get("ego_pose", sd["ego_pose_token"])
        cs = self.get("calibrated_sensor", sd["calibrated_sensor_token"])
        return transform(ep["translation"], ep["rotation"]) @ transform(cs["translation"], cs["rotation"])


def gt_ego_his_trajs(nusc: Devkit, sample, his_ts: int = 4) -> np.ndarray:
    """_fill_trainval_infos' ego history: (his_ts, 2) float32 offsets in the current LIDAR_TOP frame."""
    sd = nusc.lidar_keyframe[sample["token"]]
    pose_record = nusc.get("ego_pose", sd["ego_pose_token"])
    cs_record = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
    trajs, diffs = np.zeros((his_ts + 1, 3)), np.zeros((his_ts + 1, 3))
    cur = sample
    for i in range(his_ts, -1, -1):
        if cur is not None:
            trajs[i] = nusc.global_sensor_pose(cur)[:3, 3]
            if cur["next"] != "":
                diffs[i] = nusc.global_sensor_pose(nusc.get("sample", cur["next"]))[:3, 3] - trajs[i]
            cur = nusc.get("sample", cur["prev"]) if cur["prev"] != "" else None
        else:
            trajs[i] = trajs[i + 1] - diffs[i + 1]
            diffs[i] = diffs[i + 1]
    trajs = trajs - np.array(pose_record["translation"])
    trajs = (rotation(pose_record["rotation"]).T @ trajs.T).T  # Quaternion(...).inverse.rotation_matrix
    trajs = trajs - np.array(cs_record["translation"])
    trajs = (rotation(cs_record["rotation"]).T @ trajs.T).T
    return (trajs[1:] - trajs[:-1])[:, :2].astype(np.float32)


def hist_traj(ego_his_trajs: np.ndarray, hist_steps: int = 4) -> np.ndarray:
    """LoadAnnotations3D_E2E._load_hist_traj with use_cumsum=True."""
    his = np.asarray(ego_his_trajs, dtype=np.float32)[: min(hist_steps, len(ego_his_trajs))]
    cums = np.cumsum(his, axis=0)
    return cums - cums[-1:]


def hist_traj_str(hist: np.ndarray) -> str:
    """_build_driving_batch's text of the history."""
    return f"[PT_HIST, {', '.join(f'({pt[0]:+07.2f}, {pt[1]:+07.2f})' for pt in hist)}]"


@pytest.fixture(scope="module")
def scene(tiny_synth):
    """One scene's keyframes in order, as vlga batches them and as UniDriveVLA's golden."""
    nusc = Devkit(tiny_synth)
    first = next(s for s in nusc.tables["sample"].values() if s["prev"] == "")
    samples = [first]
    while samples[-1]["next"]:
        samples.append(nusc.get("sample", samples[-1]["next"]))
    config = SampleConfig(image_hw=(64, 96), num_sweeps=0)
    builder = nuscenes_builder(NuScenesTables(tiny_synth, VERSION), config)
    arrays = [builder.build(s["token"]).arrays for s in samples]
    batch = {k: torch.stack([torch.as_tensor(a[k]) for a in arrays]) for k in EGO_KEYS}
    golden = np.stack([hist_traj(gt_ego_his_trajs(nusc, s)) for s in samples])
    return batch, golden


def test_the_scene_covers_the_back_extrapolated_keyframes(scene):
    batch, golden = scene
    assert batch["ego_past_mask"].sum(1).tolist() == [0, 1, 2, 3, 4]
    # The filled-in positions are not the batch's zeros.
    assert np.linalg.norm(golden[:3, 0], axis=-1).min() > 0.5
    np.testing.assert_array_equal(golden[:, -1], 0.0)


def test_the_history_token_reads_unidrivevlas_hist_traj(scene):
    batch, golden = scene
    action = ActionExpert(ActionConfig(
        hidden_size=32, intermediate_size=64, num_layers=1, num_heads=2, num_kv_heads=1, head_dim=16))
    np.testing.assert_allclose(action.processor(batch)["hist_traj"].numpy(), golden, atol=2e-5, rtol=0)


def test_the_prompt_prints_unidrivevlas_hist_traj(scene):
    batch, golden = scene
    understanding = UnderstandingExpert(UnderstandingConfig())
    images = torch.zeros(len(golden), 6, 3, 64, 96)
    ids = understanding.processor({**batch, "images": images})["input_ids"]
    tokenizer = understanding.tokenizer
    for i, hist in enumerate(golden):
        command = COMMAND_TEXT[int(batch["command"][i])]
        user = USER_PROMPT.format(nav_cmd=command, hist_traj_str=hist_traj_str(hist))
        assert user in tokenizer.decode(ids[i].tolist()), f"keyframe {i}"
