"""Embed-time sharing: an expert's embed sees the features shared by the experts embedded before it, in the
same phase and across phases, and never those of later experts."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from toy import ToyConfig, ToyExpert

from vlga.experts import registry
from vlga.experts.base import Stream
from vlga.policy import ExpertSpec, PolicyConfig, VLGAPolicy


@dataclass
class ReaderConfig(ToyConfig):
    source: str = "a"


class Sharer(ToyExpert):
    def embed(self, batch, upstream):
        stream = super().embed(batch, upstream)
        return Stream(stream.tokens, stream.valid, shared={"feat": batch["a"].sum(-1)})


class Reader(ToyExpert):
    Config = ReaderConfig

    def embed(self, batch, upstream):
        self.seen = {k: set(v) for k, v in upstream.items()}
        stream = super().embed(batch, upstream)
        return Stream(stream.tokens + upstream[self.config.source]["feat"][..., None], stream.valid)


def build(frozen_sharer: bool) -> VLGAPolicy:
    registry.register("_sharer", Sharer)
    registry.register("_reader", Reader)
    try:
        experts = {"a": ExpertSpec("_sharer", {"key": "a"}),
                   "b": ExpertSpec("_reader", {"key": "b", "sees": ["a"]}),
                   "c": ExpertSpec("_reader", {"key": "c", "sees": ["a", "b"]})}
        policy = VLGAPolicy(PolicyConfig(experts=experts, planner="c"))
    finally:
        registry.unregister("_sharer")
        registry.unregister("_reader")
    if frozen_sharer:
        policy.experts["a"].requires_grad_(False)
    return policy


def test_later_embeds_see_shared_features_in_the_same_and_in_a_later_phase():
    batch = {k: torch.randn(2, 3, 8) for k in ("a", "b", "c")}
    for frozen in (False, True):  # one joint phase, or a sees-nothing prefix phase for a
        policy = build(frozen)
        result = policy.run(batch, {"c"})
        b, c = policy.experts["b"], policy.experts["c"]
        # In one phase b embeds before a has run (only a's shared features); as a frozen prefix a has run.
        assert b.seen == {"a": {"feat", "hidden"} if frozen else {"feat"}}
        assert "feat" in c.seen["a"] and "b" in c.seen and "c" not in c.seen
        moved = policy.run({**batch, "a": batch["a"] + 1.0}, {"c"})
        assert not torch.allclose(moved.streams["b"].tokens, result.streams["b"].tokens)
