"""Pictures (OpenCV, uint8 BGR): trajectories on cameras, BEV plots, and the paper's Fig. 4 panel."""

from vlga.viz.bev import render_bev, render_pointmap_bev
from vlga.viz.camera import draw_trajectories, draw_trajectory
from vlga.viz.image_io import save_png
from vlga.viz.panel import render_panel
from vlga.viz.sample import visualize_sample

__all__ = [
    "draw_trajectories",
    "draw_trajectory",
    "render_bev",
    "render_panel",
    "render_pointmap_bev",
    "save_png",
    "visualize_sample",
]
