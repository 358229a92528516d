"""The per-step ego record Bench2Drive's Efficiency / Comfortness tool reads: ``metric_info.json``.

``tools/efficiency_smoothness_benchmark.py`` opens ``<metric_dir>/<save_name>/metric_info.json`` for each
route record (``save_name`` is the record's, the one the harness appends to the agent config path) and
reads, in the file's order, a JSON object step -> ``acceleration``, ``angular_velocity``,
``forward_vector``, ``right_vector``, ``location`` (CARLA world, m/s^2, deg/s, unit vectors, m) and
``rotation`` ([roll, pitch, yaw] deg): the ego actor's getters, one entry per agent step, as the
Bench2Drive zoo agents write it (`vlga.closed_loop.smoothness` scores it).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from vlga.atomic import atomic_write_bytes

METRIC_INFO_FILE = "metric_info.json"


def _xyz(vector: Any) -> list[float]:
    return [float(vector.x), float(vector.y), float(vector.z)]


def actor_metric_frame(actor: Any) -> dict[str, list[float]]:
    """One step's entry from a ``carla.Actor`` (or anything with its getters)."""
    transform = actor.get_transform()
    rotation = transform.rotation
    return {
        "acceleration": _xyz(actor.get_acceleration()),
        "angular_velocity": _xyz(actor.get_angular_velocity()),
        "forward_vector": _xyz(transform.get_forward_vector()),
        "right_vector": _xyz(transform.get_right_vector()),
        "location": _xyz(transform.location),
        "rotation": [float(rotation.roll), float(rotation.pitch), float(rotation.yaw)],
    }


class MetricInfoRecorder:
    """Step entries of one route, rewritten to ``path`` every ``flush_every`` steps and on ``close``.

    The file is replaced atomically, so a route the harness kills mid-way leaves the steps up to the last
    flush, never a truncated JSON.
    """

    def __init__(self, path: Path, flush_every: int = 20) -> None:
        if flush_every < 1:
            raise ValueError(f"flush_every must be >= 1, got {flush_every}")
        self.path = path
        self.flush_every = flush_every
        self.frames: dict[str, dict[str, list[float]]] = {}

    def add(self, step: int, frame: dict[str, list[float]]) -> None:
        self.frames[str(step)] = frame
        if len(self.frames) % self.flush_every == 0:
            self.flush()

    def flush(self) -> None:
        atomic_write_bytes(self.path, json.dumps(self.frames).encode())

    def close(self) -> None:
        if self.frames:
            self.flush()
