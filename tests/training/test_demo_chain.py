"""The demo chain baseline -> geometry -> joint: the geometry stage, given configs/from_baseline.yaml, starts
from the baseline run's trained P and A."""

import torch
from conftest import fast

from vlga.cli import build_cli, main


def test_geometry_stage_from_the_baseline_run_inherits_its_p_and_a(workdir):
    assert main(["fit", "--config", "configs/baseline_stage.yaml", *fast()]) == 0
    ckpt = next(workdir.glob("runs/baseline_stage/version_0/checkpoints/last.ckpt"))
    ema = torch.load(ckpt, map_location="cpu", weights_only=True)["vlga_ema"]
    assert any(k.startswith("perception.front_end.") for k in ema) and any(k.startswith("action.") for k in ema)
    cli = build_cli(["--config", "configs/geometry_stage.yaml", "--config", "configs/from_baseline.yaml", *fast()],
                    run=False)
    params = dict(cli.model.policy.experts.named_parameters())
    assert not all(torch.equal(params[k], v) for k, v in ema.items())  # a fresh model differs
    cli.model.trainer = cli.trainer
    cli.model.setup("fit")
    for name, value in ema.items():
        assert torch.equal(params[name], value), name
