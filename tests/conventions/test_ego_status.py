"""vlga.conventions.ego_status is the one home of the ego-status facts: every user asks it."""

import numpy as np
import pytest
import torch

from vlga.closed_loop.config import EGO_STATUS_SOURCES
from vlga.closed_loop.observation import EgoReading, model_batch
from vlga.conventions.ego_status import AGENT_SOURCES, LAYOUT_KEYS, LAYOUT_DIMS, PLANNER_SOURCES, ego_status_from_batch
from vlga.experts.action import check_source
from vlga.metrics.planning import SETTINGS


def test_settings_and_sources_come_from_the_home():
    assert SETTINGS == ("with ego status", "without ego status") == tuple(PLANNER_SOURCES.values())
    assert EGO_STATUS_SOURCES == tuple(AGENT_SOURCES) == ("sensors", "none", "predicted")
    assert set(AGENT_SOURCES.values()) <= set(PLANNER_SOURCES)
    for source in PLANNER_SOURCES:
        check_source(source)
    with pytest.raises(ValueError, match="ego_status_source 'sensors' is not one of gt, predicted"):
        check_source("sensors")


@pytest.mark.parametrize("layout", sorted(LAYOUT_KEYS))
def test_the_agent_fills_every_key_a_layout_reads(layout):
    batch = model_batch(np.zeros((6, 8, 16, 3), np.uint8), np.zeros((6, 3, 3)), np.zeros((6, 4, 4)),
                        np.zeros((4, 2)), np.ones(4, bool), EgoReading(), 2, 4, np.zeros(2), torch.device("cpu"))
    assert set(LAYOUT_KEYS[layout]) <= set(batch)
    status = ego_status_from_batch(batch, layout, LAYOUT_DIMS[layout][-1])
    assert status.shape == (1, LAYOUT_DIMS[layout][-1])
    # and a layout reads nothing else: each of its keys is required
    for key in LAYOUT_KEYS[layout]:
        with pytest.raises(KeyError, match=f"status_layout '{layout}'.*needs batch\\['{key}'\\]"):
            ego_status_from_batch({k: v for k, v in batch.items() if k != key}, layout, LAYOUT_DIMS[layout][-1])
