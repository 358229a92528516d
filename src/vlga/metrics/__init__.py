"""Evaluation metrics: UniAD/ST-P3 open-loop planning metrics, their occupancy grid and reports."""

from vlga.metrics.occupancy import rasterize_occupancy
from vlga.metrics.planning import METRIC_KEYS, PROTOCOLS, PlanningMetrics
from vlga.metrics.report import planning_table, write_report

__all__ = [
    "METRIC_KEYS",
    "PROTOCOLS",
    "PlanningMetrics",
    "planning_table",
    "rasterize_occupancy",
    "write_report",
]
