"""Learning on the synthetic driving task: L_pmap falls in the geometry stage, and the joint stage lowers the
policy's planning error against its own untrained start."""

import lightning.pytorch as pl
import torch

from vlga.checkpoints import load_weights
from vlga.cli import build_cli
from vlga.metrics.baselines import constant_velocity_plan
from vlga.metrics import PlanningMetrics


class LossTrace(pl.Callback):
    def __init__(self):
        self.losses = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.losses.append(float(outputs["loss"]))


def build(stage: str, steps: int, lr: str, *extra: str):
    trace = LossTrace()
    cli = build_cli(["--config", f"configs/{stage}.yaml", "--trainer.max_steps", str(steps),
                     "--trainer.max_epochs", "1000", "--trainer.limit_val_batches", "0",
                     "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false",
                     "--model.optimizer.lr", lr, "--model.optimizer.warmup_steps", "20",
                     "--data.batch_size", "4", *extra], run=False)
    cli.trainer.callbacks.append(trace)
    return cli, trace.losses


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


def test_pointmap_loss_falls_and_joint_stage_learns_to_plan(workdir):
    cli, losses = build("geometry_stage", 80, "1e-3")
    cli.trainer.fit(cli.model, cli.datamodule)
    first, last = sum(losses[:10]) / 10, sum(losses[-10:]) / 10
    assert last < first - 0.1 * abs(first), f"pointmap loss did not fall: {first:.3f} -> {last:.3f}"

    cli, losses = build("joint_stage", 600, "2e-3", "--model.init_from", "runs/geometry_stage")
    # What the module's setup does at fit start, done here so the untrained start can be scored first.
    load_weights(cli.model.policy, "runs/geometry_stage")
    cli.datamodule.processor = cli.model.policy.processor()
    before, l2_cv = val_l2(cli)
    cli.trainer.fit(cli.model, cli.datamodule)
    after, _ = val_l2(cli)
    first, last = sum(losses[:20]) / 20, sum(losses[-20:]) / 20
    print(f"joint stage: loss {first:.3f} -> {last:.3f}; UniAD L2 avg {before:.3f} m untrained -> {after:.3f} m "
          f"trained; constant velocity {l2_cv:.3f} m")
    assert last < first - 0.2 * abs(first), f"joint loss did not fall: {first:.3f} -> {last:.3f}"
    # The reference is the same policy before the joint stage (geometry-stage weights, A untrained). Beating
    # constant velocity is the ablation's bar (issue #14), not this smoke test's.
    assert after < 0.7 * before, f"joint training did not lower L2 by 30 %: {before:.3f} -> {after:.3f} m"
