"""The agent's config file (YAML or JSON), mapped strictly onto ``AgentConfig``.

Example::

    checkpoint: checkpoints/vlga_base.safetensors   # a .ckpt carries its own model config
    planner_config: configs/model/vlga_base.yaml    # relative paths are relative to this file
    ego_status_source: none                   # sensors | none | predicted
    dtype: bfloat16                           # bfloat16 | float32
    device: cuda                              # one this machine has: cuda, cuda:1, cpu
    quantize: none                            # none | int8 | int8_dynamic | fp8: the frozen U / P / G backbone
    compile: false                            # true: the planner's sampling step runs compiled
    gt_pointmap_sweeps: 10                    # an oracle policy's (privileged_geometry) GT pointmap sweeps
    rig: bench2drive                          # bench2drive | synth (vlga.closed_loop.rigs.RIGS)
    controller: {turn: {kp: 0.75, ki: 0.75, kd: 0.3, window: 40}, aim_rule: segment_midpoint,
                 max_speed_mps: 5.0}         # the zoo's UniAD agent's throttle cut; VAD's is none (null)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import torch
import yaml

from vlga.closed_loop.pid import AIM_RULES, ControllerConfig
from vlga.closed_loop.rigs import RIGS
from vlga.config import ConfigError, from_dict
from vlga.conventions.ego_status import AGENT_SOURCES
from vlga.data.sample import SampleConfig
from vlga.nn.quantized import MODES as QUANTIZE_MODES

#: ``sensors``: measured speed / IMU fill the ego status. ``none`` / ``predicted``: the ego-status keys are
#: zeroed so no measurement reaches the model (the open-loop "without ego status" protocol); the value is
#: passed to the planner, which plans on the zeros or on its own prediction (vlga.conventions.ego_status).
EGO_STATUS_SOURCES = tuple(AGENT_SOURCES)
DTYPES = ("bfloat16", "float32")
#: Where the past waypoints come from: ``dead_reckoning`` from the speedometer and compass, which the harness
#: does not perturb (`vlga.closed_loop.ego_history.DeadReckoning`; the default), or ``gnss`` fixes, which carry
#: the harness's noise (≈ 0.7 m per axis on each past waypoint) unless the policy trained with it
#: (`data.past_gnss_noise_deg`). benchmarks/RESULTS.md has the closed-loop comparison.
PAST_SOURCES = ("gnss", "dead_reckoning")
#: Device types that exist on every machine (``meta``: placement without storage, for checks).
HOST_DEVICE_TYPES = ("cpu", "meta")


@dataclass(frozen=True)
class AgentConfig:
    """Everything ``VLGAAgent.setup`` reads. ``image_size`` is the model's (H, W); ``rig`` names the cameras
    the agent requests (and the calibration it gives the model); ``jpeg_quality`` re-encodes each frame as
    the training images were stored (Bench2Drive 20, the synthetic demo set 90; 0 disables)."""

    checkpoint: str
    planner_config: str | None = None  # the model YAML; needed for a .safetensors export, not for a .ckpt
    ego_status_source: str = "sensors"
    dtype: str = "bfloat16"
    #: The frozen experts' weights (vlga.quantization): a .ckpt is quantized on load; an export must have
    #: been written with the same setting (`vlga export --quantize`).
    quantize: str = "none"
    device: str = "cuda"
    rig: str = "bench2drive"
    image_size: tuple[int, int] = (544, 960)
    jpeg_quality: int = 20
    route_min_distance_m: float = 4.0
    route_max_distance_m: float = 50.0
    past_source: str = "dead_reckoning"
    #: Where ``<save name>/metric_info.json`` goes; None reads ``$SAVE_PATH`` (the zoo agents' variable),
    #: and with neither it is not written.
    metric_dir: str | None = None
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    #: Plan compiled (torch.compile: the prefix's vision tower, P's front end, G's backbone and MoT layers,
    #: and the sampling step, CUDA graphs on a GPU). A process's first route compiles over its first ticks
    #: (the demo policy on a CPU: about a minute with inductor's on-disk cache warm, minutes cold); later
    #: ticks and routes reuse it whatever the prompt's length. Off by default: benchmarks/RESULTS.md (#28).
    compile: bool = False
    #: Earlier LiDAR sweeps in the privileged GT pointmap: the data config's ``num_sweeps`` the policy was trained
    #: with (configs/data/demo.yaml: 10). Read only for a policy whose geometry expert reads the GT pointmap (the
    #: ablation's oracle), which drives only in `vlga drive`'s embedded world (`vlga.sim.gt_pointmap`).
    gt_pointmap_sweeps: int = SampleConfig().num_sweeps


def split_harness_path(path_to_conf_file: str) -> tuple[str, str | None]:
    """The leaderboard's ``setup`` argument -> (agent config path, Bench2Drive save name or None).

    Bench2Drive's ``leaderboard_evaluator`` appends ``+<save_name>`` to ``--agent-config`` before every
    route, onto the value of the route before (``conf.yaml+s1``, then ``conf.yaml+s1+s2``); the last
    segment is the current route's. The config path is the shortest ``+``-delimited prefix that is a file,
    so a ``+`` inside the path's folders still works; a path given as it is (no harness) is kept whole.
    """
    if Path(path_to_conf_file).is_file() or "+" not in path_to_conf_file:
        return path_to_conf_file, None
    parts = path_to_conf_file.split("+")
    for i in range(1, len(parts)):
        prefix = "+".join(parts[:i])
        if Path(prefix).is_file():
            return prefix, parts[-1]
    return parts[0], parts[-1]


def load_agent_config(path: str | Path) -> AgentConfig:
    """Read and validate an agent config; errors name the file and key."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: agent config not found")
    text = path.read_text()
    try:
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'} ({exc})".replace(
            "\n", " ")) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: agent config must be a mapping")
    for key in ("planner_config", "checkpoint"):
        if isinstance(data.get(key), str) and not Path(data[key]).is_absolute():
            data[key] = str(path.parent / data[key])
    cfg = from_dict(AgentConfig, data, str(path))
    if cfg.ego_status_source not in EGO_STATUS_SOURCES:
        raise ConfigError(f"{path}.ego_status_source: '{cfg.ego_status_source}' is not one of "
                          f"{', '.join(EGO_STATUS_SOURCES)}")
    if cfg.rig not in RIGS:
        raise ConfigError(f"{path}.rig: '{cfg.rig}' is not one of {', '.join(RIGS)}")
    if cfg.past_source not in PAST_SOURCES:
        raise ConfigError(f"{path}.past_source: '{cfg.past_source}' is not one of {', '.join(PAST_SOURCES)}")
    if cfg.controller.aim_rule not in AIM_RULES:
        raise ConfigError(f"{path}.controller.aim_rule: '{cfg.controller.aim_rule}' is not one of "
                          f"{', '.join(AIM_RULES)}")
    if cfg.quantize not in QUANTIZE_MODES:
        raise ConfigError(f"{path}.quantize: '{cfg.quantize}' is not one of {', '.join(QUANTIZE_MODES)}")
    if cfg.dtype not in DTYPES:
        raise ConfigError(f"{path}.dtype: '{cfg.dtype}' is not one of {', '.join(DTYPES)}")
    if cfg.gt_pointmap_sweeps < 0:
        raise ConfigError(f"{path}.gt_pointmap_sweeps: must be at least 0, got {cfg.gt_pointmap_sweeps}")
    check_device(cfg.device, f"{path}.device" + ("" if "device" in data else " (the default)"))
    return cfg


def check_device(spec: str, where: str) -> torch.device:
    """``spec`` as a torch device, refused in one line naming ``where`` when it is malformed or this machine
    lacks it (an accelerator index at or beyond its visible count, e.g. ``cuda`` with no GPU), so a route
    never starts with a model it cannot run."""
    try:
        device = torch.device(spec)
    except RuntimeError:
        raise ConfigError(f"{where}: '{spec}' is not a torch device (e.g. cuda, cuda:0, cpu)") from None
    if device.type in HOST_DEVICE_TYPES:
        return device
    try:
        count = torch.get_device_module(device.type).device_count()
    except (RuntimeError, AttributeError):  # a device type this torch build has no backend module for
        count = 0
    if (device.index or 0) >= count:
        raise ConfigError(f"{where}: '{spec}' is not on this machine ({count} {device.type} device"
                          f"{'' if count == 1 else 's'} visible); name a visible one, or cpu")
    return device
