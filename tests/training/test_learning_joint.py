"""Learning in the joint stage: the flow-matching loss falls and the policy's planning error on the val split
drops well below its own untrained start.

The stage starts from a fresh initialisation rather than from a geometry-stage run: what is tested is that the
joint stage's objective, trainable set and schedule learn to plan; that it starts from the geometry stage's
weights is `test_stages.py`'s test. The reference is the same policy before training; beating constant velocity
is the ablation's bar (issue #14), not this test's.
"""

import pytest
from learning import build, mean, val_l2

pytestmark = pytest.mark.long


def test_joint_stage_learns_to_plan(workdir):
    cli, losses = build("joint_stage", 250, "4e-3", "--model.init_from", "null")
    cli.datamodule.processor = cli.model.policy.processor()  # what the module's setup does at fit start
    before, l2_cv = val_l2(cli)
    cli.trainer.fit(cli.model, cli.datamodule)
    after, _ = val_l2(cli)
    first, last = mean(losses[:20]), mean(losses[-20:])
    print(f"joint stage: loss {first:.3f} -> {last:.3f}; UniAD L2 avg {before:.3f} m untrained -> {after:.3f} m "
          f"trained; constant velocity {l2_cv:.3f} m")
    assert last < first - 0.2 * abs(first), f"joint loss did not fall: {first:.3f} -> {last:.3f}"
    assert after < 0.7 * before, f"joint training did not lower L2 by 30 %: {before:.3f} -> {after:.3f} m"
