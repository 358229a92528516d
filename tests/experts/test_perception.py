import pytest
import torch
from safetensors.torch import save_file
from toy import toy

from vlga.config import ConfigError, from_dict
from vlga.experts.perception import PerceptionConfig, PerceptionExpert
from vlga.experts.unidrivevla_perception import UniDriveVLAPerceptionConfig
from vlga.mot import MoT


def perception(**kw) -> PerceptionExpert:
    return PerceptionExpert(PerceptionConfig(**kw))


def run_with_u(p: PerceptionExpert, batch):
    mot = MoT({"understanding": toy("x", hidden=64, ffn=128), "perception": p})
    batch = batch | {"x": torch.randn(2, 5, 8)}
    streams = {n: mot.experts[n].embed(batch, {}) for n in mot.names}
    out = mot(streams)
    return p.read(out.hidden["perception"], streams["perception"], batch), streams["perception"]


def test_query_layout_and_read_outputs_inside_the_mot():
    p = perception(num_agent_queries=9, num_map_queries=4, num_occupancy_queries=16, num_ego_queries=1)
    batch = p.example_batch(2, torch.Generator().manual_seed(0))
    out, stream = run_with_u(p, batch)
    assert stream.tokens.shape == (2, 9 + 4 + 16 + 1, 64)
    assert out["agent_logits"].shape == (2, 9, 10) and out["agent_boxes"].shape == (2, 9, 9)
    assert out["map_points"].shape == (2, 4, 20, 2) and out["occupancy_logits"].shape == (2, 8, 8)
    assert out["ego_velocity"].shape == (2, 2) and out["ego_accel"].shape == (2, 2)
    assert out["ego_command_logits"].shape == (2, 3)
    losses = p.loss(out, stream, batch)
    assert set(losses) == set(p.loss_names) and all(torch.isfinite(v) for v in losses.values())
    sum(losses.values()).backward()
    assert p.queries.grad is not None and p.ego_status_head.mlp[0].weight.grad is not None


def test_ego_head_reads_the_ego_query_only():
    p = perception()
    hidden = torch.randn(1, sum(p.counts), 64)
    base = p.read(hidden, None, {})
    hidden[:, :-1] += 1.0
    moved = p.read(hidden, None, {})
    assert torch.equal(moved["ego_velocity"], base["ego_velocity"])
    assert not torch.equal(moved["agent_boxes"], base["agent_boxes"])


def test_map_loss_is_skipped_without_map_labels():
    p = perception()
    batch = p.example_batch(2, torch.Generator().manual_seed(0))
    del batch["gt_map_pts"], batch["gt_map_labels"]
    stream = p.embed(batch, {})
    losses = p.loss(p.read(stream.tokens, stream, batch), stream, batch)
    assert "map" not in losses and {"detection", "occupancy", "ego_status"} <= set(losses)


def test_checkpoint_round_trip_is_strict(tmp_path):
    src = perception()
    path = tmp_path / "p.safetensors"
    save_file({k: v.contiguous() for k, v in src.state_dict().items()}, str(path))
    loaded = perception(checkpoint=str(path))
    assert all(torch.equal(a, b) for a, b in zip(src.state_dict().values(), loaded.state_dict().values()))
    state = dict(src.state_dict())
    state.pop("queries")
    save_file({k: v.contiguous() for k, v in state.items()}, str(tmp_path / "bad.safetensors"))
    with pytest.raises(ValueError, match=r"1 missing \(first: 'queries'\)"):
        perception(checkpoint=str(tmp_path / "bad.safetensors"))
    state["queries"] = torch.zeros(3, 64)
    save_file({k: v.contiguous() for k, v in state.items()}, str(tmp_path / "shape.safetensors"))
    with pytest.raises(ValueError, match=r"1 mis-shaped \(first: 'queries' is \[3, 64\]"):
        perception(checkpoint=str(tmp_path / "shape.safetensors"))


@pytest.mark.parametrize(("cls", "key"), [(PerceptionConfig, "freeze_checkpoint"), (PerceptionConfig, "checkpoint_format"),
                                          (UniDriveVLAPerceptionConfig, "freeze_checkpoint")])
def test_removed_checkpoint_keys_fail_in_one_line_naming_the_key(cls, key):
    with pytest.raises(ConfigError, match=rf"^model\.experts\.perception\.config: unknown key '{key}'"):
        from_dict(cls, {key: True}, "model.experts.perception.config")

