"""vlga's UniDriveVLA (front end, P, A) equals UniDriveVLA's own code on its golden vectors, in float32.

The goldens come from generate_goldens.py, which runs UniDriveVLA's planning head (its constructor, its
``forward_test`` and its planning loss) at tiny sizes. The weights reach vlga through ``vlga convert-unidrivevla``
(DeepSpeed nesting, LoRA merged into the VLM), so these tests cover the converter's mapping too. U's stream is
the golden prefix (U's own embedding is covered by the Qwen3-VL equivalence tests).
"""

from __future__ import annotations

import pytest
import torch

from vlga.config import from_dict
from vlga.experts.action import X_T, T
from vlga.experts.base import Stream
from vlga.policy import PolicyConfig, VLGAPolicy

TOL = dict(atol=1e-5, rtol=1e-5)
B, VIEWS = 2, 6
#: forward_test takes cameras in nuScenes order and shows them in this order (its images, hence its vision
#: features, are permuted so); vlga keeps the batch's order, so the golden's features are put back into it.
PROMPT_ORDER = [0, 2, 1, 4, 5, 3]
BATCH_ORDER = [PROMPT_ORDER.index(v) for v in range(VIEWS)]


@pytest.fixture(scope="module")
def policy(converted) -> VLGAPolicy:
    _, model_config = converted
    return VLGAPolicy(from_dict(PolicyConfig, model_config, "model")).eval()


def golden_batch(golden) -> dict:
    g = golden.section("inputs")
    return {
        "images": torch.zeros(B, VIEWS, 3, 64, 96), "intrinsics": g["intrinsics"], "cam_to_lidar": g["cam_to_lidar"],
        "command": g["command_onehot"].argmax(-1), "ego_accel": g["ego_accel"], "ego_yaw_rate": g["ego_yaw_rate"],
        "hist_traj": g["hist_traj"],  # UniDriveVLA's own input to its history token
    }


def prefix_stream(golden, dim: int) -> Stream:
    """The golden prefix as U's stream: embeddings, M-RoPE ids, DeepStack at the image tokens, shared levels."""
    g, o = golden.section("inputs"), golden.section("outputs")
    visual = g["visual_mask"]
    deepstack = []
    i = 0
    while f"deepstack_{i}" in g:
        deepstack.append(torch.zeros(*visual.shape, dim).masked_scatter(visual[..., None], g[f"deepstack_{i}"]))
        i += 1
    levels = torch.stack([g[f"raw_{i}"].reshape(B, VIEWS, 24, -1) for i in range(4)], dim=2)[:, BATCH_ORDER]
    shared = {"vision_levels": levels, "vision_grid": torch.tensor([4, 6, 2])}
    return Stream(g["prefix_embeds"], g["prefix_valid"], o["prefix_positions"], extras={"deepstack": deepstack},
                  shared=shared)


@pytest.fixture(scope="module")
def encoded(policy, golden):
    """U and P run as the frozen prefix (as in planning), with U's embed replaced by the golden prefix."""
    u = policy.experts["understanding"]
    stream = prefix_stream(golden, u.config.hidden_size)
    u.embed = lambda batch, upstream: stream
    batch = golden_batch(golden)
    with torch.no_grad():
        prefix, result = policy._encode(["understanding", "perception"], batch)
    return batch, prefix, result


def velocity(policy, encoded, x_t, t, source: str) -> torch.Tensor:
    batch, prefix, result = encoded
    a = policy.experts["action"]
    a.ego_status_source = source
    with torch.no_grad():
        stream = a.embed({**batch, X_T: x_t, T: t}, result.upstream())
        hidden = policy.mot({"action": stream}, prefix=prefix).hidden["action"]
    return a.read(hidden, stream, batch)["velocity"], stream


def test_front_end_fuses_levels_decodes_stage1_and_builds_p_tokens(encoded, golden):
    o = golden.section("outputs")
    _, _, result = encoded
    stream = result.streams["perception"]
    state = stream.extras["front_end"]
    for i in range(4):
        torch.testing.assert_close(state.cams.maps[:, PROMPT_ORDER, i], o[f"feature_map_{i}"], **TOL,
                                   msg=f"level {i}")
    s1 = state.stage1
    torch.testing.assert_close(s1.det.anchor, o["stage1_det_anchor"], **TOL)
    torch.testing.assert_close(s1.predictions[-1].det_logits, o["stage1_det_logits"], **TOL)
    torch.testing.assert_close(s1.det.feature, o["stage1_det_feature"], **TOL)
    torch.testing.assert_close(s1.map.anchor, o["stage1_map_anchor"], **TOL)
    torch.testing.assert_close(s1.map.feature, o["stage1_map_feature"], **TOL)
    torch.testing.assert_close(s1.ego.feature, o["stage1_ego_feature"], **TOL)
    torch.testing.assert_close(s1.motion_token, o["stage1_motion_token"], **TOL)
    torch.testing.assert_close(stream.tokens, o["perception_embs"], **TOL)


def test_p_output_and_its_ego_status_read_out(encoded, golden):
    o = golden.section("outputs")
    _, prefix, result = encoded
    out = result.outputs["perception"]
    torch.testing.assert_close(out["hidden"], o["perception_out"], **TOL)
    torch.testing.assert_close(out["ego_status"], o["ego_status"], **TOL)
    torch.testing.assert_close(out["agent_anchors"], o["det_anchor"], **TOL)
    torch.testing.assert_close(out["agent_logits"], o["det_logits"], **TOL)
    torch.testing.assert_close(out["agent_quality"], o["det_quality"], **TOL)
    torch.testing.assert_close(out["map_points"].flatten(2), o["map_points"], **TOL)
    torch.testing.assert_close(out["map_logits"], o["map_logits"], **TOL)
    torch.testing.assert_close(out["motion_logits"], o["motion_logits"], **TOL)
    torch.testing.assert_close(out["motion_trajs"], o["motion_trajs"], **TOL)


@pytest.mark.parametrize("source", ["gt", "predicted"])
def test_conditioning_and_velocity_field_along_the_sampler(policy, encoded, golden, source):
    o = golden.section("outputs")
    states, times, velocities = o[f"{source}.states"], o[f"{source}.times"], o[f"{source}.velocities"]
    for step in range(states.shape[0]):
        v, stream = velocity(policy, encoded, states[step], times[step], source)
        if step == 0:
            torch.testing.assert_close(stream.tokens, o[f"{source}.suffix"], **TOL)
        torch.testing.assert_close(v, velocities[step], **TOL, msg=f"step {step}")


@pytest.mark.parametrize("source", ["gt", "predicted"])
def test_planned_trajectory(policy, encoded, golden, source):
    batch = {**golden_batch(golden), "action_noise": golden.section("inputs")["noise"]}
    with torch.no_grad():
        plan = policy.plan(batch, ego_status_source=source)
    torch.testing.assert_close(plan["trajectory"], golden.section("outputs")[f"{source}.trajectory"], **TOL)


def test_flow_loss_at_a_training_point(policy, encoded, golden):
    g, o = golden.section("inputs"), golden.section("outputs")
    noise, actions, t = g["train_noise"], g["actions"], g["train_t"]
    x_t = t[:, None, None] * noise + (1 - t[:, None, None]) * actions
    v, stream = velocity(policy, encoded, x_t, t, "gt")
    torch.testing.assert_close(stream.tokens, o["train_suffix"], **TOL)
    torch.testing.assert_close(v, o["train_velocity"], **TOL)
    train = Stream(stream.tokens, stream.valid, extras={"noise": noise, "actions": actions, "x_t": x_t, "t": t})
    loss = policy.experts["action"].loss({"velocity": v}, train, {"ego_fut_mask": g["fut_mask"].bool()})["flow"]
    torch.testing.assert_close(loss.reshape(1), o["loss"], **TOL)
