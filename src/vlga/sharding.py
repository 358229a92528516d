"""The FSDP2 sharding plan of a policy: one unit per expert block of every MoT layer, the rest in the root.

The MoT never calls an expert layer's ``forward`` (it calls ``qkv`` and ``finish`` around one joint
attention), so ``fully_shard(layer)`` would never all-gather. Each expert block is instead sharded as one
*group* of the modules those two calls do run (``fully_shard([norm, q_proj, ...])``): the group all-gathers
at the first of them, reshards after the last, and FSDP2's backward hooks fire on their outputs and inputs.
A group per expert block, not per MoT layer, because the frozen experts of a layer run in an earlier phase
(the K/V prefix, without autograd) than the trained ones: a layer-wide group would stay gathered from the
prefix phase to the trained phase, i.e. every layer at once. All of layer i's blocks are gathered together
only while its joint attention runs, which is the peak a per-layer unit has as well.

Frozen parameters outside the layers (vision tower, DVGT-2, perception front end) stay whole on every rank
(``ignored_params``): no all-gather, no gradient, no optimizer state. Trained parameters outside the layers
(projector, pointmap decoder, action heads) are sharded in the root unit, whose forward is the policy's.
"""

from __future__ import annotations

from torch import nn
from torch.distributed.device_mesh import DeviceMesh
from torch.distributed.fsdp import MixedPrecisionPolicy, fully_shard

from vlga.policy import VLGAPolicy


def block_modules(layer: nn.Module) -> list[nn.Module]:
    """The leaf modules of one expert block that hold parameters: the ones its ``qkv``/``finish`` call."""
    leaves = [m for m in layer.modules() if not list(m.children()) and list(m.parameters(recurse=False))]
    if not leaves:
        raise ValueError(f"{type(layer).__name__}: an expert layer with no parameters cannot be sharded")
    return leaves


def shard_policy(policy: VLGAPolicy, mesh: DeviceMesh, mp_policy: MixedPrecisionPolicy | None = None,
                 reshard_after_forward: bool = True) -> VLGAPolicy:
    """Apply the plan in place (bottom-up, as FSDP2 requires); returns ``policy``."""
    mp_policy = mp_policy or MixedPrecisionPolicy()
    in_blocks: set[nn.Parameter] = set()
    for expert in policy.experts.values():
        for layer in expert.layers:
            modules = block_modules(layer)
            fully_shard(modules, mesh=mesh, mp_policy=mp_policy, reshard_after_forward=reshard_after_forward)
            in_blocks.update(p for m in modules for p in m.parameters())
    replicated = {p for p in policy.parameters() if not p.requires_grad and p not in in_blocks}
    fully_shard(policy, mesh=mesh, mp_policy=mp_policy, ignored_params=replicated)
    return policy
