"""vlga_base.yaml / vlga_large.yaml against the key sets of UniDriveVLA's released 2B / 8B models: their
stage-2 configs built by UniDriveVLA's own constructor on the meta device (generate_goldens.py --layouts).
Every release tensor is mapped onto the config's U / P / A with the shape they build, or dropped for a reason."""

from __future__ import annotations

import gzip
import json
import re
from pathlib import Path

import pytest
import torch

from vlga.convert.unidrivevla import expected_tensors, plan_conversion
from vlga.experts.action import ActionConfig

DATA = Path(__file__).parent / "data"
CONFIGS = Path(__file__).parents[3] / "configs" / "model"


@pytest.mark.parametrize("size, config", [("2b", "vlga_base.yaml"), ("8b", "vlga_large.yaml")])
def test_release_key_set_maps_onto_the_model_config(size, config):
    with gzip.open(DATA / f"unidrivevla_{size}_layout.json.gz", "rt") as f:
        layout = json.load(f)["tensors"]
    state = {k: torch.empty(shape, device="meta") for k, shape in layout.items()}
    defaults = ActionConfig()
    tensors, report = plan_conversion(state, expected_tensors(CONFIGS / config), f"UniDriveVLA {size}",
                                      (defaults.delta_mean, defaults.delta_std))
    assert len(report.mapped) + len(report.merged) + len(report.dropped) == len(layout)
    for role in ("understanding", "perception", "action"):
        assert tensors[role] and all(t.is_meta for t in tensors[role].values())
    # P's MoT layers, as the earlier layer-only key map counted them: 11 tensors a layer plus the final norm.
    p_layers = [k for k in tensors["perception"] if re.match(r"layers\.\d+\.|norm\.", k)]
    assert len(p_layers) == 11 * (28 if size == "2b" else 36) + 1
    dropped = {re.sub(r"\.\d+\.", ".N.", k) for k in report.dropped}
    assert any(".occ_decoder." in k for k in dropped) and any("ego_anchor_encoder" in k for k in dropped)
