"""`vlga test` plans from keyed initial noise (issue #29): the same noise per sample for both ego-status protocols
and for every checkpoint, whatever the batch order; K draws are K independent keyed noises whose metrics are
averaged, draw 0 being the single-draw evaluation."""

import json
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import pytest
import torch

from vlga.data.datamodule import NuScenesDataModule
from vlga.metrics.evaluation import SampleErrors
from vlga.conventions.ego_status import PLANNER_SOURCES
from vlga.metrics.planning import SETTINGS, planning_errors
from vlga.metrics.sampler_noise import keyed_noise, noise_key
from vlga.policy import load_policy_config
from vlga.training.module import VLGAModule
from vlga.training.stage import Stage

TINY = load_policy_config(Path(__file__).parents[2] / "configs/model/tiny.yaml")
TINY.experts["action"].config["num_sample_steps"] = 2  # the noise is the point here, not the integration
BATCHES = 1


def _module(weights_seed: int, **kwargs) -> VLGAModule:
    torch.manual_seed(weights_seed)
    return VLGAModule(TINY, Stage({"action.flow": 1.0}, ["action.*"]), **kwargs)


def _recording(module: VLGAModule) -> list[tuple[str, list[str], torch.Tensor | None]]:
    """Every plan the policy makes as (ego-status source, sample tokens, the initial noise it was given)."""
    calls = []
    original = module.policy.plan

    def plan(batch, *args, ego_status_source=None, **kwargs):
        noise = batch.get("action_noise")
        calls.append((ego_status_source, list(batch["sample_token"]), None if noise is None else noise.clone()))
        return original(batch, *args, ego_status_source=ego_status_source, **kwargs)

    module.policy.plan = plan
    return calls


def _test(module: VLGAModule, out: Path) -> dict:
    """`vlga test` on the demo's first BATCHES val batches -> its planning_metrics.json."""
    module.report_dir = str(out)
    trainer = pl.Trainer(accelerator="cpu", devices=1, limit_test_batches=BATCHES, logger=False,
                         enable_progress_bar=False, enable_model_summary=False, enable_checkpointing=False)
    trainer.test(module, datamodule=NuScenesDataModule(batch_size=2), verbose=False)
    return json.loads((out / "planning_metrics.json").read_text())


def _noise_per_token(calls) -> dict[tuple[str, str], torch.Tensor]:
    return {(source, token): noise[i] for source, tokens, noise in calls for i, token in enumerate(tokens)}


def test_two_checkpoints_and_both_protocols_plan_from_the_same_noise(tmp_path):
    a, b = _module(1), _module(2)
    assert any(not torch.equal(p, q) for p, q in zip(a.policy.parameters(), b.policy.parameters()))  # other weights
    calls_a, calls_b = _recording(a), _recording(b)
    _test(a, tmp_path / "a")
    _test(b, tmp_path / "b")
    assert calls_a and all(noise is not None for _, _, noise in calls_a + calls_b)
    noise_a, noise_b = _noise_per_token(calls_a), _noise_per_token(calls_b)
    tokens = sorted({token for _, token in noise_a})
    assert len(tokens) == 2 * BATCHES and set(noise_a) == set(noise_b)
    for token in tokens:
        torch.testing.assert_close(noise_a["gt", token], noise_a["predicted", token], rtol=0, atol=0)
        torch.testing.assert_close(noise_a["gt", token], noise_b["gt", token], rtol=0, atol=0)
        # a function of (seed 0, token, draw 0) alone, as an N(0, I) draw of its own generator
        expected = torch.randn(6, 2, generator=torch.Generator().manual_seed(noise_key(0, token, 0)))
        torch.testing.assert_close(noise_a["gt", token], expected, rtol=0, atol=0)
    assert not torch.equal(noise_a["gt", tokens[0]], noise_a["gt", tokens[1]])  # samples get their own noise
    # another seed, another draw: other noise
    assert not torch.equal(keyed_noise(1, tokens[:1]), keyed_noise(0, tokens[:1]))
    assert not torch.equal(keyed_noise(0, tokens[:1], draw=1), keyed_noise(0, tokens[:1]))


def _independent_metrics(module: VLGAModule, draw: int) -> dict:
    """setting -> protocol -> metrics of one draw, planned here from keyed_noise and scored sample by sample."""
    dm = NuScenesDataModule(batch_size=2)
    module.prepare(dm, load_init=False)
    dm.setup("test")
    errors = {s: [] for s in SETTINGS}
    policy = module.policy.eval()
    for i, batch in enumerate(dm.test_dataloader()):
        if i == BATCHES:
            break
        batch = dm.on_after_batch_transfer(batch, 0)
        noise = keyed_noise(0, batch["sample_token"], draw)
        for source, setting in PLANNER_SOURCES.items():
            with torch.no_grad():
                plan = policy.plan({**batch, "action_noise": noise}, ego_status_source=source)["trajectory"]
            errors[setting].append(planning_errors(plan.float(), batch["ego_fut_traj"], batch["ego_fut_mask"],
                                                   batch["occupancy"]))
    return {s: SampleErrors(torch.cat([l2 for l2, _ in e]).numpy(), torch.cat([c for _, c in e]).numpy()).metrics()
            for s, e in errors.items()}


def test_k_draws_average_k_keyed_single_draws(tmp_path):
    one = _module(3)
    three = _module(4, eval_draws=3)
    three.load_state_dict(one.state_dict())
    single = _test(one, tmp_path / "one")
    report = _test(three, tmp_path / "three")
    assert single["draws"] == {"count": 1, "seed": 0, "std": None}
    assert report["draws"]["count"] == 3 and report["draws"]["seed"] == 0
    samples = json.loads((tmp_path / "three" / "planning_samples.json").read_text())
    single_samples = json.loads((tmp_path / "one" / "planning_samples.json").read_text())
    assert samples["sample_token"] == single_samples["sample_token"]
    per_draw = [_independent_metrics(one, k) for k in range(3)]
    assert per_draw[0] != per_draw[1]  # the draws differ
    for setting in SETTINGS:
        # draw 0 of K is the single-draw evaluation, sample by sample
        np.testing.assert_array_equal(samples["policy_draws"][setting][0]["L2_m"],
                                      single_samples["errors"]["policy"][setting]["L2_m"])
        for protocol in ("stp3", "uniad"):
            assert single[setting][protocol] == pytest.approx(per_draw[0][setting][protocol], abs=1e-6)
            for key, value in report[setting][protocol].items():
                values = np.array([d[setting][protocol][key] for d in per_draw])
                assert value == pytest.approx(values.mean(), abs=1e-6), (setting, protocol, key)
                assert report["draws"]["std"][setting][protocol][key] == pytest.approx(values.std(ddof=1), abs=1e-6)
    # the reference planners do not sample: the same in both runs
    assert report["constant_velocity"] == single["constant_velocity"]


def test_draws_below_one_are_refused():
    with pytest.raises(ValueError, match="model.eval_draws"):
        _module(0, eval_draws=0)
