"""Stand-in for the leaderboard's ``AutonomousAgent`` when the leaderboard (and CARLA) is not installed.

It has the methods the leaderboard calls, so ``VLGAAgent`` can be built and stepped in tests; under the
real harness ``vlga.closed_loop.agent`` subclasses the leaderboard's class instead.
"""

from __future__ import annotations

from enum import Enum
from typing import Any


class Track(Enum):
    SENSORS = "SENSORS"
    MAP = "MAP"


class AutonomousAgent:
    """Same constructor and plan setter as the leaderboard base; no sensor interface, no simulator access."""

    def __init__(self, carla_host: str | None = None, carla_port: int | None = None,
                 debug: bool = False) -> None:
        self.track = Track.SENSORS
        # Bench2Drive's base class looks up the ego actor here; without a simulator there is none.
        self.hero_actor: Any = None
        self._global_plan: list[Any] | None = None
        self._global_plan_world_coord: list[Any] | None = None

    def setup(self, path_to_conf_file: str) -> None:
        pass

    def sensors(self) -> list[dict[str, Any]]:
        return []

    def run_step(self, input_data: dict[str, Any], timestamp: float) -> Any:
        raise NotImplementedError

    def destroy(self) -> None:
        pass

    def set_global_plan(self, global_plan_gps: list[Any], global_plan_world_coord: list[Any]) -> None:
        """Store the route as given (the leaderboard keeps one point in 50 plus turn/lane-change points)."""
        self._global_plan = list(global_plan_gps)
        self._global_plan_world_coord = list(global_plan_world_coord)
