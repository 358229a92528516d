"""The joint training step and plan() compile as one graph each (torch.compile(fullgraph=True): no graph
break, so no tokenizer or host sync inside) and agree with eager execution."""

import torch

from test_traceable import JOINT, shape_only_config
from vlga.data.random_batch import random_batch
from vlga.policy import VLGAPolicy


def tiny_policy() -> VLGAPolicy:
    torch.manual_seed(0)
    config = shape_only_config("tiny.yaml")
    for spec in config.experts.values():  # the paper configs checkpoint every expert's layers
        spec.config["gradient_checkpointing"] = True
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
