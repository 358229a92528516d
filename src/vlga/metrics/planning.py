"""Open-loop planning L2 and collision rate under the UniAD and ST-P3 protocols, as a torchmetrics ``Metric``.

The per-step arithmetic reproduces OpenDriveLab/UniAD ``PlanningMetric`` (``update`` / ``compute_L2`` /
``evaluate_coll`` in ``projects/mmdet3d_plugin/uniad/dense_heads/planning_head_plugin/planning_metrics.py``,
derived from ST-P3 ``stp3/metrics.py``); the 1 s / 2 s / 3 s read-out reproduces the two branches of
``planning_evaluation_strategy`` that UniAD PR #173 added to ``NuScenesE2EDataset.evaluate``
(``projects/mmdet3d_plugin/datasets/nuscenes_e2e_dataset.py``): ``"uniad"`` takes the per-step value at
the horizon, ``"stp3"`` the mean of the per-step values up to it (the VAD ``metric_stp3.py`` convention).

Treatment of invalid data, as in the reference:

* Masked steps (``gt_mask`` False) add 0 to the L2 sum but the sample still counts in the denominator,
  which is the number of samples for every step (UniAD multiplies the squared error by the mask and divides
  by ``total``). Collision ignores ``gt_mask``.
* A step whose GT ego box already overlaps occupancy adds nothing to the collision count, again still
  counted in the denominator. A missing frame (255 everywhere) makes the GT box collide, so it is excluded
  this way.
* The reported collision is UniAD's box collision (``obj_box_col``); its single-cell ``obj_col`` is not kept.
"""

from __future__ import annotations

import torch
from torchmetrics import Metric

from vlga.conventions.bev import OCC_GRID_SIZE
from vlga.conventions.ego_status import PLANNER_SOURCES
from vlga.conventions.horizon import NUM_FUTURE_STEPS
from vlga.metrics.collision import ego_box_collides

PROTOCOLS = ("uniad", "stp3")
#: Ego-status settings of an evaluation, in Tab. 1 order: GT ego status, or the policy's own prediction of it.
SETTINGS = tuple(PLANNER_SOURCES.values())
# 0.5 s steps: indices 1, 3, 5 are the waypoints at 1 s, 2 s, 3 s.
HORIZON_STEP_INDEX = {"1s": 1, "2s": 3, "3s": 5}
METRIC_KEYS = tuple(f"{name}_{h}" for name in ("L2", "col") for h in (*HORIZON_STEP_INDEX, "avg"))


def read_out_horizons(per_step: torch.Tensor, protocol: str) -> dict[str, torch.Tensor]:
    """Per-step (6,) -> {1s, 2s, 3s, avg}: UniAD at the step, ST-P3 mean up to it; avg of the three."""
    if protocol == "uniad":
        values = {h: per_step[i] for h, i in HORIZON_STEP_INDEX.items()}
    elif protocol == "stp3":
        values = {h: per_step[: i + 1].mean() for h, i in HORIZON_STEP_INDEX.items()}
    else:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
    values["avg"] = torch.stack(list(values.values())).mean()
    return values


def _check_inputs(pred_traj, gt_traj, gt_mask, occupancy) -> None:
    batch = pred_traj.shape[0] if pred_traj.ndim == 3 else -1
    if pred_traj.shape != (batch, NUM_FUTURE_STEPS, 2):
        raise ValueError(
            f"pred_traj must have shape (B, {NUM_FUTURE_STEPS}, 2), got {tuple(pred_traj.shape)}"
        )
    if gt_traj.shape != pred_traj.shape:
        raise ValueError(f"gt_traj must match pred_traj {tuple(pred_traj.shape)}, got {tuple(gt_traj.shape)}")
    if gt_mask.shape != (batch, NUM_FUTURE_STEPS) or gt_mask.dtype != torch.bool:
        raise ValueError(
            f"gt_mask must be bool of shape ({batch}, {NUM_FUTURE_STEPS}), "
            f"got {gt_mask.dtype} {tuple(gt_mask.shape)}"
        )
    if occupancy.shape != (batch, NUM_FUTURE_STEPS, OCC_GRID_SIZE, OCC_GRID_SIZE):
        raise ValueError(
            f"occupancy must have shape ({batch}, {NUM_FUTURE_STEPS}, {OCC_GRID_SIZE}, {OCC_GRID_SIZE}), "
            f"got {tuple(occupancy.shape)}"
        )
    if occupancy.dtype != torch.uint8:
        raise ValueError(f"occupancy must be uint8 (255 = missing frame), got {occupancy.dtype}")
    if not (torch.isfinite(pred_traj).all() and torch.isfinite(gt_traj).all()):
        raise ValueError("pred_traj and gt_traj must be finite")


def planning_errors(
    pred_traj: torch.Tensor, gt_traj: torch.Tensor, gt_mask: torch.Tensor, occupancy: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-sample terms the protocols average: (B, 6) float64 L2 in m (0 at masked steps) and (B, 6) float64
    collision, 1 where the planned box hits occupancy and the GT box does not. Inputs as in ``update``."""
    _check_inputs(pred_traj, gt_traj, gt_mask, occupancy)
    pred = pred_traj.detach().to(torch.float64)
    gt = gt_traj.detach().to(torch.float64)
    mask = gt_mask.to(torch.float64).unsqueeze(-1)
    l2_m = torch.sqrt(((pred - gt) ** 2 * mask).sum(dim=-1))
    collides = ego_box_collides(pred, occupancy) & ~ego_box_collides(gt, occupancy)
    return l2_m, collides.to(torch.float64)


class PlanningMetrics(Metric):
    """L2 (m) and collision rate (fraction) at 1/2/3 s and their mean (``METRIC_KEYS``), one protocol."""

    is_differentiable = False
    higher_is_better = False
    full_state_update = False

    def __init__(self, protocol: str = "uniad", **kwargs) -> None:
        super().__init__(**kwargs)
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
        self.protocol = protocol
        zeros = torch.zeros(NUM_FUTURE_STEPS, dtype=torch.float64)
        self.add_state("l2_sum_m", default=zeros.clone(), dist_reduce_fx="sum")
        self.add_state("collision_count", default=zeros.clone(), dist_reduce_fx="sum")
        self.add_state("sample_count", default=zeros.clone(), dist_reduce_fx="sum")

    def update(
        self, pred_traj: torch.Tensor, gt_traj: torch.Tensor, gt_mask: torch.Tensor, occupancy: torch.Tensor
    ) -> None:
        """Add a batch: trajs (B, 6, 2) m LIDAR_TOP, gt_mask (B, 6) bool, occupancy (B, 6, 200, 200)."""
        l2_m, collides = planning_errors(pred_traj, gt_traj, gt_mask, occupancy)
        self.l2_sum_m += l2_m.sum(dim=0)
        self.collision_count += collides.sum(dim=0)
        self.sample_count += l2_m.shape[0]

    def compute(self) -> dict[str, torch.Tensor]:
        """Read out ``METRIC_KEYS`` (float64 scalars); raises if no sample was seen."""
        if not bool((self.sample_count > 0).all()):
            raise RuntimeError("PlanningMetrics.compute() called before any update()")
        per_step = {"L2": self.l2_sum_m / self.sample_count, "col": self.collision_count / self.sample_count}
        return {
            f"{name}_{horizon}": value
            for name, steps in per_step.items()
            for horizon, value in read_out_horizons(steps, self.protocol).items()
        }
