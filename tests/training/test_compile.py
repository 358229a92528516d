"""The joint training step and plan() compile as one graph each (torch.compile(fullgraph=True): no graph
break, so no tokenizer or host sync inside) and agree with eager execution."""

import torch

from test_traceable import JOINT, shape_only_config
from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy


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


def test_training_step_and_plan_compile_without_graph_breaks():
    policy = tiny_policy()
    batch = policy.processor()(random_batch(2, (64, 96)))
    batch["action_noise"] = torch.randn(2, 6, 2, generator=torch.Generator().manual_seed(1))

    def step(b):
        return policy.losses(b, JOINT.active)[0]

    def plan(b):
        return policy.plan(b)["trajectory"]

    results = {}
    # Dynamo's capture is what fails on a graph break; the "eager" backend then runs the captured graph
    # as is, which keeps this test to Dynamo's cost on a shared CPU.
    compiled = lambda f: torch.compile(f, fullgraph=True, backend="eager")  # noqa: E731
    for name, run in (("eager", lambda f: f), ("compiled", compiled)):
        policy.zero_grad()
        torch.manual_seed(2)  # A draws its flow time and noise in the step
        loss = run(step)(batch)
        loss.backward()
        grads = {n: p.grad.clone() for n, p in policy.named_parameters() if p.requires_grad}
        results[name] = (loss.detach(), grads, run(plan)(batch))
    (loss_e, grads_e, traj_e), (loss_c, grads_c, traj_c) = results["eager"], results["compiled"]
    torch.testing.assert_close(loss_c, loss_e, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(traj_c, traj_e, rtol=1e-4, atol=1e-5)
    assert grads_c.keys() == grads_e.keys() and len(grads_e) > 0
    for n in grads_e:
        torch.testing.assert_close(grads_c[n], grads_e[n], rtol=1e-3, atol=1e-5, msg=n)
