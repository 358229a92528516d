"""The ego status: where the planner reads it from, how each evaluation setting and agent setting maps onto
that, and UniDriveVLA's status vector from a vlga batch in the layout of the release a checkpoint comes from.
The one home of these facts: the experts, the evaluation, the DataModules' batch keys and the closed-loop agent
ask this module.

Sources. The action expert conditions on the batch's measured status (``gt``: CAN bus / IMU) or on the
perception expert's self-prediction (``predicted``); ``vlga test`` scores the two as Tab. 1's "with" and
"without ego status" blocks. The closed-loop agent's ``sensors`` fills the batch's status keys from its
speedometer and IMU; ``none`` and ``predicted`` leave them zero, so no measurement reaches the model.

Layouts. The batch keys a layout reads are :data:`LAYOUT_KEYS`; the agent fills every layout's keys
(``vlga.closed_loop.observation``).

``nuscenes``: the leading ``status_dims`` entries of the nuScenes converter's 10-value ego status
(``get_ego_status``): the CAN-bus pose message's acceleration, rotation rate and velocity in the ego frame
(x forward, y left, z up; m/s², rad/s, m/s), then the steering angle. UniDriveVLA's nuScenes configs take 6
(its code's default is all 10). That acceleration comes from an accelerometer, so level driving reads about
+9.5 … 9.8 m/s² on z. vlga's nuScenes batches carry the planar part only (``ego_accel`` and ``ego_velocity`` on
LIDAR_TOP axes, x right / y forward, and ``ego_yaw_rate``), so the rest is filled with level driving: a_z = g,
no roll or pitch rate, v_z = 0; they carry no steering angle, so at most 9 entries.

``bench2drive``: speed, forward and leftward acceleration (the CARLA IMU's, gravity-free in the plane), the
rotation rates about the forward and the right axis (UniDriveVLA negates all three CARLA gyroscope axes, so
its second rate turns about the right axis, not the left), and the steer in force (CARLA's [-1, 1], positive
right). Its training loss drops the speed above 20 m/s and the acceleration above 40 m/s² in the plane
(:func:`ego_status_weight`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from torch import Tensor

#: The planner's ego-status source -> the evaluation setting it is scored under, in Tab. 1's order.
PLANNER_SOURCES = {"gt": "with ego status", "predicted": "without ego status"}
#: The closed-loop agent's ``ego_status_source`` -> the planner's.
AGENT_SOURCES = {"sensors": "gt", "none": "gt", "predicted": "predicted"}

STANDARD_GRAVITY_M_S2 = 9.80665
STATUS_DIMS = 6
#: The nuScenes converter's entries vlga's batches carry: acceleration, rotation rate, velocity; not the steer.
MAX_NUSCENES_DIMS = 9
#: Bench2Drive's ego-status loss ignores a speed above this (m/s) and a planar acceleration above
#: ``MAX_SPEED / (0.1 s × 5 frames per keyframe)`` (m/s²), as abnormal readings.
B2D_MAX_SPEED_M_S = 20.0
B2D_MAX_ACCEL_M_S2 = B2D_MAX_SPEED_M_S / 0.5


#: The batch keys each layout reads (``nuscenes`` reads ``ego_velocity`` only beyond 6 entries).
LAYOUT_KEYS = {"nuscenes": ("ego_accel", "ego_yaw_rate", "ego_velocity"),
               "bench2drive": ("ego_velocity", "ego_accel", "ego_angular_velocity", "ego_last_steer")}


def _require(batch: Mapping[str, Any], keys: tuple[str, ...], layout: str) -> None:
    for key in keys:
        if key not in batch:
            raise KeyError(f"UniDriveVLA ego status (status_layout '{layout}') needs batch['{key}']")


def _nuscenes(batch: Mapping[str, Any], dims: int) -> Tensor:
    """ego_accel (B, 2) LIDAR_TOP m/s², ego_yaw_rate (B,) rad/s [, ego_velocity (B, 2) LIDAR_TOP m/s] ->
    (B, dims) of: a_x, a_y, a_z (ego frame, m/s²), roll, pitch, yaw rate (rad/s), v_x, v_y, v_z (m/s)."""
    _require(batch, LAYOUT_KEYS["nuscenes"][:3 if dims > 6 else 2], "nuscenes")
    accel, yaw_rate = batch["ego_accel"].float(), batch["ego_yaw_rate"].float()
    zero = torch.zeros_like(yaw_rate)
    columns = [accel[:, 1], -accel[:, 0], torch.full_like(zero, STANDARD_GRAVITY_M_S2), zero, zero, yaw_rate]
    if dims > 6:
        velocity = batch["ego_velocity"].float()
        columns += [velocity[:, 1], -velocity[:, 0], zero]
    return torch.stack(columns[:dims], dim=-1)


def _bench2drive(batch: Mapping[str, Any], dims: int) -> Tensor:
    """ego_velocity, ego_accel (B, 2), ego_angular_velocity (B, 3) on LIDAR_TOP axes, ego_last_steer (B,) ->
    (B, 6): speed (m/s), a_forward, a_left (m/s²), rate about forward, about right (rad/s), steer."""
    _require(batch, LAYOUT_KEYS["bench2drive"], "bench2drive")
    velocity, accel = batch["ego_velocity"].float(), batch["ego_accel"].float()
    rate = batch["ego_angular_velocity"].float()
    # LIDAR_TOP is right-handed x right, y forward: about forward is +y, about right is +x.
    return torch.stack([velocity[:, 1], accel[:, 1], -accel[:, 0], rate[:, 1], rate[:, 0],
                        batch["ego_last_steer"].float()], dim=-1)


STATUS_LAYOUTS: dict[str, Callable[[Mapping[str, Any], int], Tensor]] = {"nuscenes": _nuscenes,
                                                                          "bench2drive": _bench2drive}
#: The status sizes each layout can fill from vlga's batches.
LAYOUT_DIMS = {"nuscenes": range(1, MAX_NUSCENES_DIMS + 1), "bench2drive": range(STATUS_DIMS, STATUS_DIMS + 1)}


def check_layout(layout: str, where: str, dims: int = STATUS_DIMS, dims_key: str = "status_dims") -> None:
    """Raise a ValueError naming ``where`` (the layout's config key) unless ``layout`` is a known status layout,
    or naming ``dims_key`` unless that layout can give ``dims`` values."""
    if layout not in STATUS_LAYOUTS:
        raise ValueError(f"{where}: '{layout}' is not one of {', '.join(STATUS_LAYOUTS)}")
    allowed = LAYOUT_DIMS[layout]
    if dims not in allowed:
        raise ValueError(f"{dims_key} is {dims}: status_layout '{layout}' gives {allowed.start} … {allowed.stop - 1} "
                         "values from vlga's batches")


def ego_status_from_batch(batch: Mapping[str, Any], layout: str = "nuscenes", dims: int = STATUS_DIMS) -> Tensor:
    """A vlga batch -> (B, dims) ego status in ``layout`` (see the module docstring)."""
    check_layout(layout, "status_layout", dims)
    return STATUS_LAYOUTS[layout](batch, dims)


def ego_status_weight(status: Tensor, layout: str) -> Tensor:
    """(B, S) status from :func:`ego_status_from_batch` -> (B, S) per-entry loss weight (0 drops an abnormal
    reading: Bench2Drive's speed above 20 m/s, planar acceleration above 40 m/s²; nuScenes keeps all)."""
    check_layout(layout, "status_layout")
    weight = torch.ones_like(status)
    if layout == "bench2drive":
        weight[:, 0] = (status[:, 0] <= B2D_MAX_SPEED_M_S).to(status.dtype)
        weight[:, 1:3] = (torch.linalg.vector_norm(status[:, 1:3], dim=-1, keepdim=True)
                          <= B2D_MAX_ACCEL_M_S2).to(status.dtype)
    return weight


def example_status_inputs(batch_size: int, generator: torch.Generator, layout: str,
                          dims: int = STATUS_DIMS) -> dict[str, Tensor]:
    """The batch keys ``layout`` (at ``dims`` values) reads beyond ``ego_accel`` and ``ego_yaw_rate``, for
    example batches."""
    check_layout(layout, "status_layout", dims)
    if layout == "nuscenes" and dims <= STATUS_DIMS:
        return {}
    b = batch_size
    velocity = {"ego_velocity": torch.stack([torch.zeros(b), 5.0 + torch.randn(b, generator=generator)], dim=-1)}
    if layout == "nuscenes":
        return velocity
    return {**velocity, "ego_angular_velocity": 0.02 * torch.randn(b, 3, generator=generator),
            "ego_last_steer": 0.1 * torch.randn(b, generator=generator)}
