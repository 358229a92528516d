"""Fixtures of the data tests: a tiny synthetic nuScenes-format set shared by the session."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_synth(tmp_path_factory) -> Path:
    """A 3-scene synthetic set (2 train, 1 val), 5 keyframes, small images."""
    from vlga.data.synth import SynthConfig, generate

    root = tmp_path_factory.mktemp("synth")
    generate(
        root,
        SynthConfig(
            num_scenes=3,
            keyframes_per_scene=5,
            val_scenes=1,
            image_hw=(56, 100),
            lidar_beams=12,
            lidar_azimuths=200,
            pre_sweeps=3,
        ),
    )
    return root
