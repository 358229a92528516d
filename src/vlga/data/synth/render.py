"""Camera rendering of the synthetic world: sky/ground per pixel ray, road and boxes as painter's polygons.

Polygons are clipped at a near plane in camera coordinates, then filled with sub-pixel vertices (cv2
``shift``); cv2 puts pixel centres on integers, our convention at +0.5, hence the half-pixel offset.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from vlga.data.synth.world import LANE_WIDTH_M, RoadPath

NEAR_M = 0.2
DRAW_RANGE_M = 90.0
_SHIFT = 4
SKY_RGB = np.array([150, 185, 225], dtype=np.float64)
GRASS_RGB = np.array([70, 110, 60], dtype=np.float64)
ROAD_RGB = (85, 85, 90)
MARK_RGB = (235, 235, 235)
CATEGORY_RGB = {
    "vehicle.car": (40, 70, 200),
    "vehicle.truck": (230, 140, 30),
    "human.pedestrian.adult": (200, 40, 40),
    "movable_object.barrier": (230, 220, 60),
    "movable_object.debris": (125, 100, 75),
}
# Box faces as corner indices; corners are (+-l/2, +-w/2, +-h/2) with bit 0 -> x, bit 1 -> y, bit 2 -> z.
_FACES = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
_FACE_NORMALS_LOCAL = np.array([[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [-1, 0, 0], [1, 0, 0]], float)
_LIGHT = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])


@dataclass(frozen=True)
class GroundPolygons:
    """Flat road polygons, world frame: (P, 4, 3) quads, (P, 3) RGB, (P, 2) centre xy for culling."""

    quads: np.ndarray
    colours: np.ndarray
    centres_xy: np.ndarray


def road_polygons(road: RoadPath, step_m: float = 2.0) -> GroundPolygons:
    """Road surface (parking strip, ego and oncoming lanes), solid edges, dashed centre line, in draw order."""
    s = np.arange(road.s[0], road.s[-1] - step_m, step_m)

    def strips(s0: np.ndarray, s1: np.ndarray, d0: float, d1: float) -> np.ndarray:
        corners = [
            road.pose(s0, np.full_like(s0, d0))[0],
            road.pose(s1, np.full_like(s0, d0))[0],
            road.pose(s1, np.full_like(s0, d1))[0],
            road.pose(s0, np.full_like(s0, d1))[0],
        ]
        xy = np.stack(corners, axis=1)
        return np.concatenate([xy, np.zeros(xy.shape[:2] + (1,))], axis=2)

    half = LANE_WIDTH_M / 2
    parts = [(strips(s, s + step_m, -half - LANE_WIDTH_M, half + LANE_WIDTH_M), ROAD_RGB)]
    for d in (-half, half + LANE_WIDTH_M):
        parts.append((strips(s, s + step_m, d - 0.08, d + 0.08), MARK_RGB))
    dash = np.arange(road.s[0], road.s[-1] - 3.0, 9.0)
    parts.append((strips(dash, dash + 3.0, half - 0.07, half + 0.07), MARK_RGB))
    quads = np.concatenate([p for p, _ in parts])
    colours = np.concatenate([np.tile(c, (len(p), 1)) for p, c in parts]).astype(np.float64)
    return GroundPolygons(quads, colours, quads[:, :, :2].mean(axis=1))


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Polygon (n, 3) in camera coordinates -> the part with z >= NEAR_M (Sutherland-Hodgman, one plane)."""
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        a_in, b_in = a[2] >= NEAR_M, b[2] >= NEAR_M
        if a_in:
            out.append(a)
        if a_in != b_in:
            out.append(a + (b - a) * (NEAR_M - a[2]) / (b[2] - a[2]))
    return np.array(out)


def _fill(image: np.ndarray, poly_cam: np.ndarray, k: np.ndarray, colour: np.ndarray) -> None:
    if poly_cam[:, 2].min() < NEAR_M:
        poly_cam = _clip_near(poly_cam)
        if len(poly_cam) < 3:
            return
    uv = (poly_cam @ k.T)[:, :2] / poly_cam[:, 2:3]
    # Keep vertices in a range cv2's fixed-point arithmetic handles; the visible region is unaffected.
    uv = np.clip(uv - 0.5, -1e4, 1e4)
    cv2.fillPoly(image, [np.round(uv * (1 << _SHIFT)).astype(np.int32)], colour.tolist(), cv2.LINE_8, _SHIFT)


@functools.lru_cache(maxsize=64)
def _sky_and_ground(
    k_flat: tuple[float, ...], world_z_in_cam: tuple[float, ...], height_m: float, image_hw: tuple[int, int]
) -> np.ndarray:
    """Read-only (H, W, 3) uint8 background of one view. On flat ground it depends only on K, the camera's
    tilt and its height, so a closed loop rendering every tick computes it once per camera."""
    h, w = image_hw
    k = np.array(k_flat).reshape(3, 3)
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rays = np.stack([(cols - k[0, 2]) / k[0, 0], (rows - k[1, 2]) / k[1, 1], np.ones_like(cols)], -1)
    dz = rays @ np.array(world_z_in_cam) / np.linalg.norm(rays, axis=-1)
    # Ground fades to a haze colour with distance, which gives the horizon a depth cue.
    ground_dist = np.where(dz < 0, height_m / np.maximum(-dz, 1e-6), np.inf)
    haze = np.clip(ground_dist / 150.0, 0, 1)[..., None]
    image = np.where(dz[..., None] < 0, GRASS_RGB * (1 - haze) + SKY_RGB * haze, SKY_RGB).astype(np.uint8)
    image.flags.writeable = False
    return image


def _may_be_visible(polys_cam: np.ndarray, k: np.ndarray, image_hw: tuple[int, int]) -> np.ndarray:
    """(P, n, 3) camera-frame polygons -> (P,) bool; False only where a polygon cannot touch the image:
    wholly behind the near plane, or wholly in front of it and projecting outside (2 px margin)."""
    h, w = image_hw
    z = polys_cam[..., 2]
    in_front = z.min(axis=1) >= NEAR_M
    uv = (polys_cam @ k.T)[..., :2] / np.maximum(z, NEAR_M)[..., None]
    outside = (
        (uv[..., 0].max(axis=1) < -2)
        | (uv[..., 0].min(axis=1) > w + 2)
        | (uv[..., 1].max(axis=1) < -2)
        | (uv[..., 1].min(axis=1) > h + 2)
    )
    return (z.max(axis=1) >= NEAR_M) & ~(in_front & outside)


def box_corners(centre: np.ndarray, size_wlh: np.ndarray, yaw: float) -> np.ndarray:
    """One box -> (8, 3) world corners in the bit order used by ``_FACES``."""
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1
    local = (bits - 0.5) * np.array([size_wlh[1], size_wlh[0], size_wlh[2]])
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return local @ rot.T + centre


def render_camera(
    cam_to_global: np.ndarray,
    k: np.ndarray,
    image_hw: tuple[int, int],
    ground: GroundPolygons,
    centres: np.ndarray,
    sizes_wlh: np.ndarray,
    yaws: np.ndarray,
    categories: list[str],
) -> np.ndarray:
    """Render one view -> (H, W, 3) uint8 RGB; boxes and road are the same geometry the LiDAR sees."""
    h, w = image_hw
    rot, cam_pos = cam_to_global[:3, :3], cam_to_global[:3, 3]
    image = _sky_and_ground(tuple(k.ravel()), tuple(rot[2]), float(cam_pos[2]), (h, w)).copy()
    world_to_cam_rot, world_to_cam_t = rot.T, -rot.T @ cam_pos
    near = np.linalg.norm(ground.centres_xy - cam_pos[:2], axis=1) < DRAW_RANGE_M
    quads_cam = ground.quads[near] @ world_to_cam_rot.T + world_to_cam_t
    visible = _may_be_visible(quads_cam, k, image_hw)
    for quad, colour in zip(quads_cam[visible], ground.colours[near][visible]):
        _fill(image, quad, k, colour)
    distance = np.linalg.norm(centres - cam_pos, axis=1)
    for b in np.argsort(-distance):
        if distance[b] > DRAW_RANGE_M:
            continue
        corners = box_corners(centres[b], sizes_wlh[b], yaws[b])
        corners_cam = corners @ world_to_cam_rot.T + world_to_cam_t
        if not _may_be_visible(corners_cam[None], k, image_hw)[0]:
            continue
        c, s = np.cos(yaws[b]), np.sin(yaws[b])
        normals = _FACE_NORMALS_LOCAL @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
        base = np.array(CATEGORY_RGB.get(categories[b], (160, 160, 160)), dtype=np.float64)
        for face, normal in zip(_FACES, normals):
            if np.dot(normal, cam_pos - corners[face].mean(axis=0)) <= 0:
                continue  # back face
            shade = 0.45 + 0.55 * max(float(normal @ _LIGHT), 0.0)
            _fill(image, corners_cam[face], k, base * shade)
    return image
