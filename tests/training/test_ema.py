"""EMA of trainable parameters: the averaging recurrence, its warm-up, and swapping for evaluation."""

from types import SimpleNamespace

import torch
from torch import nn

from vlga.training.callbacks import EMA


def fake_module():
    experts = nn.Linear(3, 2)
    experts.bias.requires_grad_(False)  # frozen: must not be averaged
    return SimpleNamespace(policy=SimpleNamespace(experts=experts))


def test_shadow_follows_the_warmed_up_recurrence():
    module, trainer = fake_module(), SimpleNamespace(global_step=0)
    ema = EMA(momentum=0.1, warmup_steps=4)
    ema.on_fit_start(trainer, module)
    assert set(ema.shadow) == {"weight"}
    w = module.policy.experts.weight
    expected = w.detach().clone()
    for step in range(1, 8):
        with torch.no_grad():
            w.add_(torch.randn_like(w))
        trainer.global_step = step
        ema.on_train_batch_end(trainer, module, None, None, step)
        m = 0.1 + 0.9 * max(0.0, 1 - (step - 1) / 4)  # 1 → 0.1 linearly over the warm-up, then 0.1
        expected = (1 - m) * expected + m * w.detach()
        torch.testing.assert_close(ema.shadow["weight"], expected)
    # an accumulation micro-batch (no optimizer step) leaves the shadow alone
    before = ema.shadow["weight"].clone()
    ema.on_train_batch_end(trainer, module, None, None, 99)
    assert torch.equal(ema.shadow["weight"], before)


def test_evaluation_swaps_in_the_average_and_back():
    module, trainer = fake_module(), SimpleNamespace(global_step=0)
    ema = EMA(momentum=0.5, warmup_steps=0)
    ema.on_fit_start(trainer, module)
    w = module.policy.experts.weight
    live = w.detach().clone() + 1.0
    with torch.no_grad():
        w.copy_(live)
    ema.on_validation_start(trainer, module)
    torch.testing.assert_close(w.detach(), ema.shadow["weight"])
    ema.on_validation_end(trainer, module)
    torch.testing.assert_close(w.detach(), live)
