"""The UniDriveVLA-based model configs build on the meta device with its release's sizes; the baseline
overlay validates on the geometry stage."""

import pytest
from test_configs import CONFIGS, meta_policy, parse_only


def test_the_baseline_overlay_validates_on_the_geometry_stage():
    cfg = parse_only(["--config", str(CONFIGS / "geometry_stage.yaml"), "--config", str(CONFIGS / "from_baseline.yaml")])
    assert cfg.model.init_from == "runs/baseline_stage" and cfg.model.init_strict is False


@pytest.mark.parametrize("name", ["vlga_base.yaml", "vlga_large.yaml", "vlga_base_b2d.yaml"])
def test_unidrivevla_p_and_a_at_release_sizes(name):
    policy = meta_policy(name)
    p, a = policy.experts["perception"], policy.experts["action"]
    c = p.config.front_end
    # UniDriveVLA's P tokens: 900 det | 100 map | 625 occupancy (none on Bench2Drive) | ego | 900 motion.
    assert sum(p.front_end.counts) == 900 + 100 + (0 if "b2d" in name else 625) + 1 + 900
    assert c.vision_dim == policy.experts["understanding"].config.vision.hidden_size
    assert c.num_levels == len(policy.experts["understanding"].config.vision.deepstack_visual_indexes) + 1
    assert a.tokens.num_condition_tokens == (1 if "b2d" in name else 2)
    # Each release's ego-status layout: nuScenes' CAN bus, or Bench2Drive's speed / IMU / last steer.
    layout = "bench2drive" if "b2d" in name else "nuscenes"
    assert p.config.status_layout == a.config.status_layout == layout
