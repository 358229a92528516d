"""The FSDP2 sharding plan of a policy: one unit per expert block of every MoT layer, the rest in the root.

The MoT never calls an expert layer's ``forward`` (it calls ``qkv`` and ``finish`` around one joint
attention), so ``fully_shard(layer)`` would never all-gather. Each expert block is instead sharded as one
*group* of the modules those two calls do run (``fully_shard([norm, q_proj, ...])``): the group all-gathers
at the first of them, reshards after the last, and FSDP2's backward hooks fire on their outputs and inputs.
A group per expert block, not per MoT layer, because the frozen experts of a layer run in an earlier phase
(the K/V prefix, without autograd) than the trained ones: a layer-wide group would stay gathered from the
prefix phase to the trained phase, i.e. every layer at once. All of layer i's blocks are gathered together
only while its joint attention runs, which is the peak a per-layer unit has as well.

Each trained part outside the layers that an expert calls as a module (projector, pointmap decoder, action
tokens and head, final norms) is a unit of its own, gathered around its ``forward`` and the other methods it
lists in ``forward_methods`` (A's tokens: the per-plan conditioning and the per-step action tokens), so the
1 B-parameter pointmap decoder of VLGA-Large is not held gathered through the whole step. Frozen parameters
outside the layers (vision tower, DVGT-2, perception front end) stay whole on every rank
(``ignored_params``): no all-gather, no gradient, no optimizer state. What is left (parameters an expert holds
itself, e.g. view embeddings) is in the root unit, whose forward is the policy's.
"""

from __future__ import annotations

from torch import nn
from torch.distributed.device_mesh import DeviceMesh
from torch.distributed.fsdp import fully_shard, register_fsdp_forward_method

from vlga.policy import VLGAPolicy


def block_modules(layer: nn.Module) -> list[nn.Module]:
    """The leaf modules of one expert block that hold parameters: the ones its ``qkv``/``finish`` call."""
    leaves = [m for m in layer.modules() if not list(m.children()) and list(m.parameters(recurse=False))]
    if not leaves:
        raise ValueError(f"{type(layer).__name__}: an expert layer with no parameters cannot be sharded")
    return leaves


def trained_parts(policy: VLGAPolicy) -> list[nn.Module]:
    """Each expert's direct submodules other than its layers that hold trainable parameters."""
    return [child for expert in policy.experts.values() for child in expert.children()
            if child is not expert.layers and any(p.requires_grad for p in child.parameters())]


def shard_policy(policy: VLGAPolicy, mesh: DeviceMesh) -> VLGAPolicy:
    """Apply the plan in place (bottom-up, as FSDP2 requires) over the 1-D data-parallel ``mesh``; returns
    ``policy``. No FSDP mixed-precision casts: each parameter is gathered in its stored dtype, and the trainer's
    bf16 autocast does the compute casts as it does unsharded, so a sharded step computes what one process does."""
    blocks = [block_modules(layer) for expert in policy.experts.values() for layer in expert.layers]
    in_blocks = {id(p) for modules in blocks for m in modules for p in m.parameters()}
    # Chosen before sharding: fully_shard replaces each parameter it manages with a new (DTensor) one.
    replicated = {p for p in policy.parameters() if not p.requires_grad and id(p) not in in_blocks}
    for modules in blocks:
        fully_shard(modules, mesh=mesh)
    for part in trained_parts(policy):
        fully_shard(part, mesh=mesh, ignored_params=replicated)
        for method in getattr(part, "forward_methods", ()):  # e.g. A's per-plan and per-step token calls
            register_fsdp_forward_method(part, method)
    fully_shard(policy, mesh=mesh, ignored_params=replicated)
    register_fsdp_forward_method(policy, "plan")
    return policy
