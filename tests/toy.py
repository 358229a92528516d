"""A minimal test-only expert: embeds raw vectors from the batch, so MoT tests control every input."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from vlga.experts.base import Expert, ExpertConfig, Stream
from vlga.mot import MoT, MoTConfig


@dataclass
class ToyConfig(ExpertConfig):
    key: str = "x"  # batch[key]: (B, N, input_dim); batch[key + "_valid"] optional (B, N) bool
    input_dim: int = 8
    own_positions: bool = False


class ToyExpert(Expert):
    Config = ToyConfig
    loss_names = ("toy",)

    def __init__(self, config: ToyConfig):
        super().__init__(config)
        self.inp = nn.Linear(config.input_dim, config.hidden_size)
        if config.own_positions:
            self.position_rule = "own"

    def embed(self, batch, upstream):
        x = batch[self.config.key]
        valid = batch.get(self.config.key + "_valid")
        if valid is None:
            valid = torch.ones(x.shape[:2], dtype=torch.bool)
        pos = None
        if self.config.own_positions:
            pos = torch.arange(x.shape[1]).expand(3, x.shape[0], -1)
        seg = batch.get(self.config.key + "_segment")
        return Stream(self.inp(x), valid, pos, seg)

    def read(self, hidden, stream, batch):
        return {"hidden": hidden}

    def loss(self, outputs, stream, batch):
        return {"toy": outputs["hidden"].pow(2).mean()}

    def example_batch(self, batch_size, generator):
        return {self.config.key: torch.randn(batch_size, 5, self.config.input_dim, generator=generator)}


def toy(key: str, sees=(), pattern="bidirectional", hidden=32, ffn=48, layers=2, own=False, **kw) -> ToyExpert:
    return ToyExpert(ToyConfig(key=key, sees=list(sees), pattern=pattern, hidden_size=hidden,
                               intermediate_size=ffn, num_layers=layers, own_positions=own, **kw))


LENGTHS = {"u": 6, "p": 4, "g": 5, "a": 3}


def vlga_like(backend="sdpa"):
    experts = {"u": toy("u", pattern="causal", own=True), "p": toy("p", sees=["u"], hidden=24),
               "g": toy("g", sees=["u", "p"], hidden=40), "a": toy("a", sees=["u", "p", "g"], hidden=16)}
    return MoT(experts, MoTConfig(rope_theta=1e4, attention_backend=backend))


def batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    b = {n: torch.randn(2, l, 8, generator=g) for n, l in LENGTHS.items()}
    b["u_valid"] = torch.tensor([[True] * 6, [True] * 4 + [False] * 2])
    return b


@torch.no_grad()
def run(mot, b):
    return mot({n: e.embed(b, {}) for n, e in mot.experts.items()}).hidden


def changed(x, y):
    return not torch.allclose(x, y, atol=1e-6)


