"""The joint training step and plan() compile as one graph each (torch.compile(fullgraph=True): no graph
break, so no tokenizer or host sync inside) and agree with eager execution."""

import pytest
import torch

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
