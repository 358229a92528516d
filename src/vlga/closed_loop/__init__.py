"""Closed-loop evaluation on Bench2Drive: the leaderboard agent and the result aggregator (``b2d_score``)."""

from vlga.closed_loop.agent import VLGAAgent, get_entry_point
from vlga.closed_loop.planner import Planner

__all__ = ["Planner", "VLGAAgent", "get_entry_point"]
