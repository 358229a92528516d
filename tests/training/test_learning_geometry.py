"""Learning in the geometry stage: L_pmap falls on the synthetic driving task."""

import pytest
from learning import build, mean

pytestmark = pytest.mark.long


def test_pointmap_loss_falls_in_the_geometry_stage(workdir):
    cli, losses = build("geometry_stage", 80, "1e-3")
    cli.trainer.fit(cli.model, cli.datamodule)
    first, last = mean(losses[:10]), mean(losses[-10:])
    assert last < first - 0.1 * abs(first), f"pointmap loss did not fall: {first:.3f} -> {last:.3f}"
