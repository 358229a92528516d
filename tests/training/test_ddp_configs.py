"""Every shipped stage and ablation config trains under the paper's trainer settings on two gloo ranks.

The paper configs (configs/nuscenes/*) run DDP without an unused-parameter search (``strategy: ddp``),
bf16-mixed, with gradient accumulation, EMA and step checkpoints. Here one process pair runs `vlga fit` (in
process, as under torchrun) with those settings at the tiny size, one config after another, so the cost of
starting ranks and importing Lightning is paid once: the stage chain of the README (baseline, geometry from the
baseline, joint from the geometry stage) and each configs/ablation/*.yaml on the joint stage, two optimizer
steps each, so DDP's check of the first update's gradients runs at the third micro-batch. The joint stage is
also stopped after one step and resumed from its step checkpoint, and must end bitwise where the straight run
ends, drawing the same flow-matching noise; the two ranks and the two micro-batches of an update draw their own.
The same pair then trains the joint stage under VLGA-Large's ShardedStrategy (a sharded step checkpoint, a
resume from it) and runs `vlga test` on it sharded, which must score every sample as one process does.
"""

from __future__ import annotations

import json
import os
import shutil
from datetime import timedelta
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from vlga.experts.action import ActionExpert

pytestmark = pytest.mark.long

CONFIGS = Path(__file__).parents[2] / "configs"
WORLD, STEPS = 2, 2
# The paper overlays' trainer settings (configs/nuscenes/*.yaml) at 2 CPU ranks x 1 sample x 2 accumulated.
PAPER = ["--trainer.accelerator", "cpu", "--trainer.devices", str(WORLD), "--trainer.strategy", "ddp",
         "--trainer.precision", "bf16-mixed", "--trainer.accumulate_grad_batches", "2", "--data.batch_size", "1",
         "--checkpoint.every_n_train_steps", "1", "--trainer.limit_val_batches", "0",
         "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false"]


#: VLGA-Large's strategy (configs/nuscenes/*_large.yaml), as an overlay laid over PAPER's `ddp`.
SHARDED = "trainer:\n  strategy: {class_path: vlga.training.strategy.ShardedStrategy}\n"
#: `vlga test` of the sharded run on the first 4 val samples: 2 ranks x 2 batches of 1, or 4 batches on one.
TEST = ["--config", "configs/joint_stage.yaml", "--trainer.logger.init_args.save_dir", "sharded",
        "--trainer.accelerator", "cpu", "--data.batch_size", "1", "--trainer.enable_progress_bar", "false"]


def stage_runs() -> list[tuple[str, list[str]]]:
    """(run name = its logger name, config files): the README chain, then every ablation row on the joint stage
    (rows starting from null train from scratch, from_baseline.yaml being the ablation runner's business)."""
    runs = [("baseline_stage", ["configs/baseline_stage.yaml"]),
            ("geometry_stage", ["configs/geometry_stage.yaml", "configs/from_baseline.yaml"]),
            ("joint_stage", ["configs/joint_stage.yaml"])]
    for row in sorted((CONFIGS / "ablation").glob("*.yaml")):
        runs.append((f"ablation_{row.stem}", ["configs/joint_stage.yaml", f"configs/ablation/{row.name}"]))
    return runs


def record_draws(draws: dict[str, list], current: list[str]) -> None:
    """Each training embed of A appends the flow time and noise it drew to ``draws[current[0]]`` (in call
    order: step, then micro-batch)."""
    embed = ActionExpert.embed

    def recording(self, batch, upstream):
        stream = embed(self, batch, upstream)
        if "t" in stream.extras:
            draws[current[0]].append(torch.cat([stream.extras["t"].flatten(),
                                                stream.extras["noise"].flatten()]).tolist())
        return stream

    ActionExpert.embed = recording  # in this spawned rank only


def rank_main(rank: int, work: str) -> None:
    os.chdir(work)
    # As torchrun: Lightning takes the processes as launched for it and the group as made.
    os.environ.update(LOCAL_RANK=str(rank), NODE_RANK="0", WORLD_SIZE=str(WORLD), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT="29511")
    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{work}/pg", rank=rank, world_size=WORLD,
                            timeout=timedelta(seconds=120))  # a rank left waiting fails instead of hanging
    from vlga.cli import main

    draws: dict[str, list] = {}
    current = [""]
    record_draws(draws, current)
    fits = [(name, [a for c in configs for a in ("--config", c)], ["--trainer.max_steps", str(STEPS)])
            for name, configs in stage_runs()]
    split = ["--config", "configs/joint_stage.yaml", "--trainer.logger.init_args.save_dir", "split"]
    fits += [("split", split, ["--trainer.max_steps", "1"]),
             ("resumed", split, ["--trainer.max_steps", str(STEPS), "--ckpt_path", "last"])]
    sharded = ["--config", "configs/joint_stage.yaml", "--trainer.logger.init_args.save_dir", "sharded"]
    fits += [("sharded", sharded, ["--trainer.max_steps", "1", "--config", "sharded.yaml"]),
             ("sharded_resumed", sharded, ["--trainer.max_steps", str(STEPS), "--ckpt_path", "last",
                                           "--config", "sharded.yaml"])]
    for name, configs, extra in fits:
        current[0], draws[name] = name, []
        code = main(["fit", *configs, *PAPER, *extra])
        if code != 0:
            raise AssertionError(f"rank {rank}: vlga fit of {name} exited with {code}")
    code = main(["test", *TEST, "--trainer.devices", str(WORLD), "--trainer.limit_test_batches", "2",
                 "--model.report_dir", "sharded_test", "--config", "sharded.yaml"])
    if code != 0:
        raise AssertionError(f"rank {rank}: vlga test under ShardedStrategy exited with {code}")
    Path(f"{work}/draws_rank{rank}.json").write_text(json.dumps(draws))
    dist.destroy_process_group()


def last_checkpoint(work: Path, save_dir: str, name: str) -> dict:
    """The newest version's last.ckpt (a resumed fit logs into a version of its own)."""
    path = max(work.glob(f"{save_dir}/{name}/version_*/checkpoints/last.ckpt"),
               key=lambda p: int(p.parents[1].name.removeprefix("version_")))
    return torch.load(path, map_location="cpu", weights_only=True)


def test_every_shipped_config_trains_checkpoints_and_resumes_under_two_rank_ddp(tmp_path, monkeypatch):
    shutil.copytree(CONFIGS, tmp_path / "configs")
    (tmp_path / "sharded.yaml").write_text(SHARDED)
    mp.spawn(rank_main, args=(str(tmp_path),), nprocs=WORLD, join=True)

    for name, _ in stage_runs():  # a step checkpoint of the last update, with its EMA
        ckpt = last_checkpoint(tmp_path, "runs", name)
        assert ckpt["global_step"] == STEPS and ckpt["vlga_ema"], name

    straight, resumed = last_checkpoint(tmp_path, "runs", "joint_stage"), last_checkpoint(tmp_path, "split",
                                                                                          "joint_stage")
    assert resumed["global_step"] == STEPS
    for part in ("state_dict", "vlga_ema"):
        assert straight[part].keys() == resumed[part].keys()
        for k, v in straight[part].items():
            assert torch.equal(resumed[part][k], v), f"{part}.{k}"

    draws = [json.loads((tmp_path / f"draws_rank{r}.json").read_text()) for r in range(WORLD)]
    for r in range(WORLD):  # 2 steps x 2 micro-batches; the resumed run's step equals the straight run's
        assert len(draws[r]["joint_stage"]) == 2 * STEPS and len(draws[r]["resumed"]) == 2
        assert draws[r]["resumed"] == draws[r]["joint_stage"][2:]
        assert draws[r]["split"] == draws[r]["joint_stage"][:2]
    # Every (rank, step, micro-batch) of the straight run drew its own flow time and noise.
    every = [tuple(d) for r in range(WORLD) for d in draws[r]["joint_stage"]]
    assert len(set(every)) == len(every) == WORLD * 2 * STEPS

    # ShardedStrategy: the resumed run's step checkpoint is a directory of per-rank shards, and `vlga test` on
    # its two ranks scores each sample as one process scoring the same checkpoint does (noise keyed by sample).
    shards = max((tmp_path / "sharded/joint_stage").glob("version_*/checkpoints/last.ckpt"),
                 key=lambda p: int(p.parents[1].name.removeprefix("version_")))
    assert shards.is_dir() and len(list(shards.glob("*.distcp"))) == WORLD
    monkeypatch.chdir(tmp_path)
    from vlga.cli import main

    assert main(["test", *TEST, "--trainer.devices", "1", "--trainer.limit_test_batches", "4",
                 "--model.report_dir", "single_test"]) == 0
    sharded, single = (json.loads((tmp_path / d / "planning_samples.json").read_text())
                       for d in ("sharded_test", "single_test"))
    assert sorted(sharded["sample_token"]) == sorted(single["sample_token"]) and len(single["sample_token"]) == 4
    rows = {t: i for i, t in enumerate(single["sample_token"])}
    order = [rows[t] for t in sharded["sample_token"]]
    for setting, errors in single["errors"]["policy"].items():
        got = torch.tensor(sharded["errors"]["policy"][setting]["L2_m"])
        want = torch.tensor(errors["L2_m"])[order]
        torch.testing.assert_close(got, want, atol=1e-4, rtol=0)  # metres; fp32 all-gathers are exact
