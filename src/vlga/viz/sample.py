"""Write the three pictures of one sample (batch_format.md keys, no batch axis): cameras, BEV, panel."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from vlga.viz.bev import DEFAULT_SCALE_PX_PER_M, draw_bev_trajectory, render_bev, render_pointmap_bev
from vlga.viz.camera import NUSCENES_LIDAR_GROUND_Z_M, draw_trajectories
from vlga.viz.colors import GT_BGR, PRED_BGR
from vlga.viz.image_io import save_png
from vlga.viz.panel import camera_rig, render_panel, rgb_chw_to_bgr_hwc

REQUIRED_KEYS = ("images", "intrinsics", "cam_to_lidar", "ego_fut_traj", "ego_fut_mask")


def _gt_traj(sample: Mapping[str, np.ndarray]) -> np.ndarray:
    """GT waypoints (K, 2) m: the future steps that exist (ego_fut_mask)."""
    return np.asarray(sample["ego_fut_traj"], dtype=np.float64)[
        np.asarray(sample["ego_fut_mask"], dtype=bool)
    ]


def _agent_boxes(sample: Mapping[str, np.ndarray]) -> np.ndarray | None:
    if "gt_boxes" not in sample:
        return None
    boxes = np.asarray(sample["gt_boxes"])
    mask = np.asarray(sample.get("gt_boxes_mask", np.ones(len(boxes), dtype=bool)), dtype=bool)
    return boxes[mask]


def visualize_sample(
    sample: Mapping[str, np.ndarray],
    pred_traj: np.ndarray,
    pred_pointmap: np.ndarray | None,
    out_dir: str | os.PathLike,
    ground_z_m: float = NUSCENES_LIDAR_GROUND_Z_M,
    scale_px_per_m: float = DEFAULT_SCALE_PX_PER_M,
) -> list[Path]:
    """Write cameras.png, bev.png, panel.png; pred_traj (6, 2) m, pred_pointmap (V, H, W, 3) m, LIDAR_TOP.

    Without ``pred_pointmap`` the panel shows the sample's GT ``pointmap`` (where ``pointmap_valid``).
    """
    missing = [key for key in REQUIRED_KEYS if key not in sample]
    if missing:
        raise ValueError(f"sample lacks keys {missing}")
    pred = np.asarray(pred_traj, dtype=np.float64)
    if pred.shape != (6, 2):
        raise ValueError(f"pred_traj must have shape (6, 2), got {pred.shape}")
    gt = _gt_traj(sample)
    cameras = [
        draw_trajectories(view, pred, gt, k, t, ground_z_m)
        for view, k, t in zip(
            rgb_chw_to_bgr_hwc(sample["images"]), sample["intrinsics"], sample["cam_to_lidar"], strict=True
        )
    ]
    bev = render_bev(pred, gt, _agent_boxes(sample), scale_px_per_m)

    if pred_pointmap is not None:
        cloud, title = render_pointmap_bev(pred_pointmap, None, scale_px_per_m), "predicted pointmap"
    elif "pointmap" in sample:
        cloud = render_pointmap_bev(sample["pointmap"], sample.get("pointmap_valid"), scale_px_per_m)
        title = "GT pointmap"
    else:
        raise ValueError("pred_pointmap is None and sample has no 'pointmap' to show instead")
    draw_bev_trajectory(cloud, gt, scale_px_per_m, GT_BGR)
    draw_bev_trajectory(cloud, pred, scale_px_per_m, PRED_BGR)

    out = Path(out_dir)
    return [
        save_png(out / "cameras.png", camera_rig(cameras)),
        save_png(out / "bev.png", bev),
        save_png(out / "panel.png", render_panel(cameras, cloud, title)),
    ]
