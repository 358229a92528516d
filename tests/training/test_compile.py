"""The joint training step and plan() compile as one graph each (torch.compile(fullgraph=True): no graph
break, so no tokenizer or host sync inside) and agree with eager execution; the agent's compiled plan
(plan(compile=True)) reuses its graphs across ticks."""

import pytest
import torch
from torch._dynamo.testing import CompileCounter

from test_traceable import JOINT, shape_only_config
from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy

pytestmark = pytest.mark.long


#: tiny.yaml with one block per stack: Dynamo's capture costs per traced op, and the second block of a stack
#: runs the same code as the first (U's vision block 0 still feeds the DeepStack injection, P's front end keeps
#: its decoder layer before and after the MoT). Every expert kind stays, and the sampling loop (two steps).
ONE_BLOCK = {"understanding": {"num_layers": 1, "vision": {"depth": 1}},
             "perception": {"num_layers": 1},
             "geometry": {"num_layers": 1, "backbone": {"type": "dvgt2", "config": {
                 "preset": "tiny", "depth": 1, "encoder": {"depth": 1, "num_heads": 2}}},
                 "decoder": {"num_layers": 1, "num_heads": 4, "ffn_ratio": 4, "head_hidden_size": 64}},
             "action": {"num_layers": 1}}


def tiny_policy() -> VLGAPolicy:
    torch.manual_seed(0)
    config = shape_only_config("tiny.yaml")
    for name, spec in config.experts.items():  # the paper configs checkpoint every expert's layers
        spec.config.update(ONE_BLOCK[name], gradient_checkpointing=True)
    policy = VLGAPolicy(config)
    JOINT.apply(policy)
    return policy


def policy_and_batch() -> tuple[VLGAPolicy, dict]:
    policy = tiny_policy()
    batch = policy.processor()(random_batch(2, (64, 96)))
    batch["action_noise"] = torch.randn(2, 6, 2, generator=torch.Generator().manual_seed(1))
    return policy, batch


def compiled(f):
    """Dynamo's capture is what fails on a graph break; the "eager" backend then runs the captured graph as is,
    which keeps these tests to Dynamo's cost on a shared CPU."""
    return torch.compile(f, fullgraph=True, backend="eager")


def test_training_step_compiles_without_graph_breaks():
    policy, batch = policy_and_batch()

    def step(b):
        return policy.losses(b, JOINT.active)[0]

    results = {}
    for name, run in (("eager", lambda f: f), ("compiled", compiled)):
        policy.zero_grad()
        torch.manual_seed(2)  # A draws its flow time and noise in the step
        loss = run(step)(batch)
        loss.backward()
        grads = {n: p.grad.clone() for n, p in policy.named_parameters() if p.requires_grad}
        results[name] = (loss.detach(), grads)
    (loss_e, grads_e), (loss_c, grads_c) = results["eager"], results["compiled"]
    torch.testing.assert_close(loss_c, loss_e, rtol=1e-4, atol=1e-5)
    assert grads_c.keys() == grads_e.keys() and len(grads_e) > 0
    for n in grads_e:
        torch.testing.assert_close(grads_c[n], grads_e[n], rtol=1e-3, atol=1e-5, msg=n)


def test_plan_compiles_without_graph_breaks():
    policy, batch = policy_and_batch()

    def plan(b):
        return policy.plan(b)["trajectory"]

    trajectories = []
    for run in (lambda f: f, compiled):
        torch.manual_seed(2)  # the same generator state for both, should anything in plan() draw from it
        trajectories.append(run(plan)(batch))
    torch.testing.assert_close(trajectories[1], trajectories[0], rtol=1e-4, atol=1e-5)


def test_the_agents_compiled_plan_reuses_its_graphs_across_prompt_lengths_and_equals_eager():
    """plan(compile=True) on the agent's path: the prefix's static parts (U's vision tower, P's front end, G's
    backbone), the prefix's MoT layers and the sampling step compiled. A new prompt length (the past
    waypoints' text) recompiles only the two that see it, once, with the length dynamic; a third reuses them."""
    policy = tiny_policy().eval()
    counter = CompileCounter()  # runs the graphs Dynamo captured as they are, and counts the captures
    policy.compile_planning(backend=counter)
    lean = {"prefix_outputs": False, "split_attention": True}

    def tick(seed: int, past_shift: float = 0.0) -> dict:
        raw = random_batch(1, (64, 96), seed=seed)
        raw["ego_past_traj"] = raw["ego_past_traj"] + past_shift  # the prompt prints it: another length
        batch = policy.processor()(raw)
        batch["action_noise"] = torch.randn(1, 6, 2, generator=torch.Generator().manual_seed(seed + 1))
        return batch

    first = tick(0)
    policy.plan(first, **lean)  # einops registers its torch backend on first use, which a graph traced before
    # that would guard on
    # the next tick: other images, status and noise, the same prompt; then two other pasts, two other lengths
    later = {**first, "images": tick(1)["images"], "ego_velocity": first["ego_velocity"] + 1.0,
             "action_noise": tick(1)["action_noise"]}
    batches = [first, later, tick(0, past_shift=-3.0), tick(0, past_shift=40.0)]
    lengths = [b["input_ids"].shape[1] for b in batches]
    assert lengths[0] == lengths[1] and len(set(lengths)) == 3
    frames = []
    for batch in batches:
        compiled = policy.plan(batch, compile=True, **lean)["trajectory"]
        frames.append(counter.frame_count)
        torch.testing.assert_close(compiled, policy.plan(batch, **lean)["trajectory"], atol=1e-5, rtol=0)
    # 3 static parts + the MoT + the step (fullgraph: a graph break would have raised), then MoT and step again
    assert frames == [5, 5, 7, 7] and counter.op_count > 0
    assert "forward" not in vars(policy.mot)  # outside a compiled plan the parts run eager
