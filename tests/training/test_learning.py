"""Learning on the synthetic driving task: L_pmap falls in the geometry stage, and the joint-stage policy
plans better than constant-velocity extrapolation (the trajectories there depend on the 3-D scene)."""

import lightning.pytorch as pl
import torch

from vlga.cli import build_cli
from vlga.heads.baselines import constant_velocity_plan
from vlga.metrics import PlanningMetrics


class LossTrace(pl.Callback):
    def __init__(self):
        self.losses = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.losses.append(float(outputs["loss"]))


def fit(stage: str, steps: int, lr: str, *extra: str):
    trace = LossTrace()
    cli = build_cli(["--config", f"configs/{stage}.yaml", "--trainer.max_steps", str(steps),
                     "--trainer.max_epochs", "1000", "--trainer.limit_val_batches", "0",
                     "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false",
                     "--model.optimizer.lr", lr, "--model.optimizer.warmup_steps", "20",
                     "--data.batch_size", "4", *extra], run=False)
    cli.trainer.callbacks.append(trace)
    cli.trainer.fit(cli.model, cli.datamodule)
    return cli, trace.losses


def test_pointmap_loss_falls_and_policy_beats_constant_velocity(workdir):
    _, losses = fit("geometry_stage", 80, "1e-3")
    first, last = sum(losses[:10]) / 10, sum(losses[-10:]) / 10
    assert last < first - 0.1 * abs(first), f"pointmap loss did not fall: {first:.3f} -> {last:.3f}"

    cli, _ = fit("joint_stage", 600, "2e-3", "--model.init_from", "runs/geometry_stage")
    module, dm = cli.model.eval(), cli.datamodule
    dm.setup("validate")
    ours, cv = PlanningMetrics(protocol="uniad"), PlanningMetrics(protocol="uniad")
    with torch.no_grad():
        for batch in dm.val_dataloader():
            batch = dm.on_after_batch_transfer(batch, 0)
            args = (batch["ego_fut_traj"], batch["ego_fut_mask"], batch["occupancy"])
            ours.update(module.plan(batch, "gt"), *args)
            cv.update(constant_velocity_plan(batch["ego_velocity"]), *args)
    l2, l2_cv = float(ours.compute()["L2_avg"]), float(cv.compute()["L2_avg"])
    assert l2 < 0.9 * l2_cv, f"policy L2 {l2:.3f} m does not beat constant velocity {l2_cv:.3f} m by 10 %"
