"""Rigid-transform helpers: quaternions (w, x, y, z as nuScenes stores them), 4x4 poses, yaw."""

from __future__ import annotations

import numpy as np


def quat_to_rot(q_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    rot = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return rot.reshape(q.shape[:-1] + (3, 3))


def yaw_to_quat(yaw_rad: np.ndarray) -> np.ndarray:
    """(...,) rotation angle about +z -> (..., 4) quaternion (w, x, y, z)."""
    half = 0.5 * np.asarray(yaw_rad, dtype=np.float64)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def rot_to_quat(rot: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) quaternion (w, x, y, z) with w >= 0."""
    m = np.asarray(rot, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    out = np.asarray(q)
    return out if out[0] >= 0 else -out


def make_pose(rotation_wxyz: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Quaternion + translation (child frame expressed in parent) -> (4, 4) child-to-parent transform."""
    pose = np.eye(4)
    pose[:3, :3] = quat_to_rot(rotation_wxyz)
    pose[:3, 3] = np.asarray(translation, dtype=np.float64)
    return pose


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """(4, 4) rigid transform -> its inverse, without a general matrix inverse."""
    inv = np.eye(4)
    rot_t = pose[:3, :3].T
    inv[:3, :3] = rot_t
    inv[:3, 3] = -rot_t @ pose[:3, 3]
    return inv


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) transform to (N, 3) points -> (N, 3)."""
    return points @ pose[:3, :3].T + pose[:3, 3]


def yaw_of(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (...,) heading of the rotated +x axis in the parent xy plane, rad CCW."""
    return np.arctan2(rot[..., 1, 0], rot[..., 0, 0])


def wrap_angle(angle_rad: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle_rad) + np.pi) % (2 * np.pi) - np.pi
