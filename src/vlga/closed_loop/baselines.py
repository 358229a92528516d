"""Reference agents driven through the same loop as ``VLGAAgent``: constant velocity."""

from __future__ import annotations

from torch import Tensor

from vlga.closed_loop.agent import VLGAAgent
from vlga.closed_loop.config import AgentConfig, load_agent_config
from vlga.closed_loop.planner import Planner
from vlga.metrics.baselines import constant_velocity_plan

#: What ``ConstantVelocityAgent.setup("")`` uses: measured speed, the synthetic rig's GNSS mount, CPU.
CONSTANT_VELOCITY_CONFIG = AgentConfig(checkpoint="", ego_status_source="sensors", dtype="float32",
                                       device="cpu", rig="synth")


class ConstantVelocityPlanner:
    """Plans the measured velocity held for 3 s: (B, 6, 2) m, LIDAR frame (the open-loop baseline)."""

    def plan(self, batch: dict[str, Tensor], ego_status_source: str) -> Tensor:
        if ego_status_source != "sensors":
            raise ValueError(f"constant velocity needs the measured speed (ego_status_source: sensors), got "
                             f"'{ego_status_source}'")
        return constant_velocity_plan(batch["ego_velocity"].float())


class ConstantVelocityAgent(VLGAAgent):
    """``VLGAAgent`` with ``ConstantVelocityPlanner``: same route following and PID control, no cameras
    (the plan needs only the speedometer). ``setup("")`` uses ``CONSTANT_VELOCITY_CONFIG``; a config file
    may set the rig, controller and route settings (its checkpoint is ignored)."""

    camera_names = ()

    def setup(self, path_to_conf_file: str) -> None:
        self.configure(load_agent_config(path_to_conf_file) if path_to_conf_file else CONSTANT_VELOCITY_CONFIG)

    def _load_planner(self) -> Planner:
        return ConstantVelocityPlanner()


def get_entry_point() -> str:
    """Name of the agent class, as the leaderboard looks it up."""
    return "ConstantVelocityAgent"
