"""What the two learning tests share: a stage's CLI with a loss trace, and the val split's planning error."""

import lightning.pytorch as pl
import torch

from vlga.cli import build_cli
from vlga.metrics import PlanningMetrics
from vlga.metrics.baselines import constant_velocity_plan


class LossTrace(pl.Callback):
    def __init__(self):
        self.losses = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.losses.append(float(outputs["loss"]))


def build(stage: str, steps: int, lr: str, *extra: str):
    """``vlga fit --config configs/STAGE.yaml`` for ``steps`` optimizer steps at ``lr``, not yet run."""
    trace = LossTrace()
    cli = build_cli(["--config", f"configs/{stage}.yaml", "--trainer.max_steps", str(steps),
                     "--trainer.max_epochs", "1000", "--trainer.limit_val_batches", "0",
                     "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false",
                     "--model.optimizer.lr", lr, "--model.optimizer.warmup_steps", "20",
                     "--data.batch_size", "4", *extra], run=False)
    cli.trainer.callbacks.append(trace)
    return cli, trace.losses


def mean(values: list[float]) -> float:
    return sum(values) / len(values)


def val_l2(cli) -> tuple[float, float]:
    """UniAD-protocol L2 avg (m) of the policy and of constant velocity on the val split (GT ego status)."""
    module, dm = cli.model, cli.datamodule
    training = module.training
    module.eval()
    dm.setup("validate")
    ours, cv = PlanningMetrics(protocol="uniad"), PlanningMetrics(protocol="uniad")
    with torch.no_grad():
        for batch in dm.val_dataloader():
            batch = dm.on_after_batch_transfer(batch, 0)
            args = (batch["ego_fut_traj"], batch["ego_fut_mask"], batch["occupancy"])
            ours.update(module.plan(batch, "gt"), *args)
            cv.update(constant_velocity_plan(batch["ego_velocity"]), *args)
    module.train(training)
    return float(ours.compute()["L2_avg"]), float(cv.compute()["L2_avg"])
