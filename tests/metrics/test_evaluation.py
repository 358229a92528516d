"""Per-sample evaluation: the same numbers as PlanningMetrics, per-kind groups, seed means, the policy's draws,
bootstrap intervals against scipy's percentile bootstrap and the normal approximation, paired differences."""

import numpy as np
import pytest
import torch
from scipy import stats

from vlga.metrics import PlanningMetrics
from vlga.metrics.evaluation import (
    Evaluation,
    EvaluationBuilder,
    SampleErrors,
    bootstrap_interval,
    mean_and_std,
    merge,
    paired_bootstrap,
    scenario_kind,
)


def _batch(n, seed):
    g = torch.Generator().manual_seed(seed)
    occ = (torch.rand(n, 6, 200, 200, generator=g) > 0.97).to(torch.uint8)
    gt = torch.cumsum(torch.rand(n, 6, 2, generator=g) * torch.tensor([0.4, 3.0]), dim=1)
    mask = torch.rand(n, 6, generator=g) > 0.1
    return {"ego_fut_traj": gt, "ego_fut_mask": mask, "occupancy": occ}


def _pred(batch, seed):
    g = torch.Generator().manual_seed(seed)
    return batch["ego_fut_traj"] + torch.randn(batch["ego_fut_traj"].shape, generator=g) * 2.0


def _reference(batches, preds, protocol):
    metric = PlanningMetrics(protocol=protocol)
    for batch, pred in zip(batches, preds):
        metric.update(pred, batch["ego_fut_traj"], batch["ego_fut_mask"], batch["occupancy"])
    return {k: float(v) for k, v in metric.compute().items()}


def _builder(batches, preds, descriptions):
    builder = EvaluationBuilder()
    for i, (batch, pred) in enumerate(zip(batches, preds)):
        n = len(pred)
        builder.add_samples([f"tok{i}_{j}" for j in range(n)], descriptions[i])
        builder.add("policy", "with ego status", pred, batch)
    return builder.build()


def test_scenario_kind_reads_the_synthetic_description_only():
    assert scenario_kind("synthetic stop") == "stop"
    assert scenario_kind("synthetic curve_left") == "curve_left"
    assert scenario_kind("Night, rain, parked trucks") is None  # real nuScenes
    assert scenario_kind(None) is None and scenario_kind("") is None


def test_per_sample_errors_give_planning_metrics_numbers_overall_and_per_kind():
    batches = [_batch(3, 0), _batch(4, 1)]
    preds = [_pred(b, 10 + i) for i, b in enumerate(batches)]
    kinds = [["synthetic stop", "synthetic swerve", None], ["synthetic stop"] * 2 + ["synthetic swerve", "x"]]
    evaluation = _builder(batches, preds, kinds)
    results = evaluation.results("policy")["with ego status"]
    for protocol in ("stp3", "uniad"):
        expected = _reference(batches, preds, protocol)
        assert results[protocol] == pytest.approx(expected, abs=1e-12)
    assert any(results["uniad"][k] > 0 for k in ("col_1s", "col_2s", "col_3s"))  # collisions are exercised

    per_kind = evaluation.per_kind("policy")
    assert sorted(per_kind) == ["stop", "swerve"]  # None and non-synthetic descriptions are in no group
    # stop: samples 0 of batch 0, 0 and 1 of batch 1; swerve: 1 of batch 0, 2 of batch 1
    for kind, picks in {"stop": [(0, [0]), (1, [0, 1])], "swerve": [(0, [1]), (1, [2])]}.items():
        sub_batches = [{k: v[idx] for k, v in batches[b].items()} for b, idx in picks]
        sub_preds = [preds[b][idx] for b, idx in picks]
        for protocol in ("stp3", "uniad"):
            assert per_kind[kind]["with ego status"][protocol] == pytest.approx(
                _reference(sub_batches, sub_preds, protocol), abs=1e-12)
    assert _builder(batches, preds, [None, None]).per_kind("policy") is None


def test_json_round_trip_alignment_and_merge():
    batches = [_batch(3, 2), _batch(2, 3)]
    evaluation = _builder(batches, [_pred(b, 5) for b in batches], [["synthetic follow"] * 3, [None] * 2])
    again = Evaluation.from_json(evaluation.to_json())
    assert again.results() == evaluation.results() and again.kinds == evaluation.kinds
    order = evaluation.sample_tokens[::-1]
    flipped = evaluation.aligned_to(order)
    np.testing.assert_array_equal(flipped.errors["policy"]["with ego status"].l2_m,
                                  evaluation.errors["policy"]["with ego status"].l2_m[::-1])
    with pytest.raises(ValueError, match="different samples"):
        evaluation.aligned_to(order[1:])
    # two ranks, the padded sampler repeating the first sample on the second rank
    first = Evaluation(evaluation.sample_tokens[:3], evaluation.kinds[:3],
                       {"policy": {"with ego status": evaluation.errors["policy"]["with ego status"].take([0, 1, 2])}})
    second = Evaluation(evaluation.sample_tokens[3:] + evaluation.sample_tokens[:1], evaluation.kinds[3:] + evaluation.kinds[:1],
                        {"policy": {"with ego status": evaluation.errors["policy"]["with ego status"].take([3, 4, 0])}})
    merged = merge([first, second])
    assert merged.sample_tokens == evaluation.sample_tokens and merged.results() == evaluation.results()


def test_mean_and_std_over_seeds_and_the_seed_mean_of_errors():
    batch = _batch(5, 4)
    runs = [_builder([batch], [_pred(batch, s)], [[None] * 5]) for s in range(3)]
    mean, std = mean_and_std([r.results() for r in runs])
    values = np.array([r.results()["with ego status"]["stp3"]["L2_avg"] for r in runs])
    assert mean["with ego status"]["stp3"]["L2_avg"] == pytest.approx(values.mean())
    assert std["with ego status"]["stp3"]["L2_avg"] == pytest.approx(values.std(ddof=1))
    assert mean_and_std([runs[0].results()])[1]["with ego status"]["uniad"]["col_avg"] == 0.0
    # the metrics of the sample-wise seed mean are the mean of the seeds' metrics (the read-out is linear)
    seed_mean = SampleErrors.mean([r.errors["policy"]["with ego status"] for r in runs]).metrics()
    for protocol in ("stp3", "uniad"):
        assert seed_mean[protocol] == pytest.approx(mean["with ego status"][protocol], abs=1e-12)


def _errors(n, seed):
    rng = np.random.default_rng(seed)
    l2 = np.abs(rng.normal(1.0, 0.6, size=(n, 6))) * np.arange(1, 7)
    col = (rng.random((n, 6)) < 0.15).astype(np.float64)
    return SampleErrors(l2, col)


def test_bootstrap_matches_scipys_percentile_bootstrap():
    errors = _errors(300, 0)
    ours = bootstrap_interval(errors, resamples=20000, seed=1)
    # independent per-sample statistics: UniAD L2 at 2 s is step 3; ST-P3 L2 avg is the mean of the
    # running means up to steps 1, 3 and 5; collision at 3 s (UniAD) is step 5
    per_sample = {("uniad", "L2_2s"): errors.l2_m[:, 3],
                  ("stp3", "L2_avg"): (errors.l2_m[:, :2].mean(1) + errors.l2_m[:, :4].mean(1) + errors.l2_m.mean(1)) / 3,
                  ("uniad", "col_3s"): errors.collision[:, 5]}
    for (protocol, key), values in per_sample.items():
        ref = stats.bootstrap((values,), np.mean, method="percentile", n_resamples=20000, random_state=2,
                              confidence_level=0.95).confidence_interval
        low, high = ours[protocol][key]
        width = ref.high - ref.low
        assert abs(low - ref.low) < 0.03 * width and abs(high - ref.high) < 0.03 * width, (key, ours[protocol][key], ref)
        # and the normal approximation mean ± 1.96 s / sqrt(n)
        half = 1.96 * values.std(ddof=1) / np.sqrt(len(values))
        assert low == pytest.approx(values.mean() - half, abs=0.06 * width)
        assert high == pytest.approx(values.mean() + half, abs=0.06 * width)


def test_bootstrap_is_reproducible_and_refuses_nonsense():
    errors = _errors(20, 3)
    assert bootstrap_interval(errors, 200, seed=4) == bootstrap_interval(errors, 200, seed=4)
    constant = SampleErrors(np.ones((10, 6)), np.zeros((10, 6)))
    assert bootstrap_interval(constant, 50)["uniad"]["L2_avg"] == pytest.approx((1.0, 1.0))
    with pytest.raises(ValueError):
        bootstrap_interval(errors, 0)
    with pytest.raises(ValueError):
        bootstrap_interval(SampleErrors(np.zeros((0, 6)), np.zeros((0, 6))))


def test_draws_are_averaged_kept_per_draw_and_survive_json_alignment_and_merge():
    batches = [_batch(3, 6), _batch(2, 7)]
    builder = EvaluationBuilder()
    for i, batch in enumerate(batches):
        builder.add_samples([f"tok{i}_{j}" for j in range(len(batch["ego_fut_traj"]))], None)
        for draw in range(3):
            builder.add("policy", "with ego status", _pred(batch, 20 + 3 * i + draw), batch, draw)
        builder.add("constant_velocity", "with ego status", _pred(batch, 40 + i), batch)
    evaluation = builder.build()
    assert evaluation.draws == 3
    singles = [_builder(batches, [_pred(b, 20 + 3 * i + draw) for i, b in enumerate(batches)], [None, None])
               for draw in range(3)]
    for draw, single in enumerate(singles):
        assert evaluation.draw_results()[draw] == single.results()
    mean = mean_and_std([s.results() for s in singles])[0]["with ego status"]
    for protocol in ("stp3", "uniad"):
        assert evaluation.results()["with ego status"][protocol] == pytest.approx(mean[protocol], abs=1e-12)
    again = Evaluation.from_json(evaluation.to_json())
    assert again.draw_results() == evaluation.draw_results() and again.results() == evaluation.results()
    flipped = evaluation.aligned_to(evaluation.sample_tokens[::-1])
    np.testing.assert_array_equal(flipped.policy_draws["with ego status"][1].l2_m,
                                  evaluation.policy_draws["with ego status"][1].l2_m[::-1])
    index = [[0, 1, 2], [3, 4]]
    parts = [Evaluation([evaluation.sample_tokens[i] for i in idx], [None] * len(idx),
                        {p: {s: e.take(idx) for s, e in per.items()} for p, per in evaluation.errors.items()},
                        {s: [e.take(idx) for e in d] for s, d in evaluation.policy_draws.items()}) for idx in index]
    assert merge(parts).draw_results() == evaluation.draw_results()
    assert "policy_draws" not in singles[0].to_json() and singles[0].draws == 1
    with pytest.raises(ValueError, match="only the policy"):
        builder.add("standing_still", "with ego status", _pred(batches[0], 1), batches[0], 1)
    gap = EvaluationBuilder()
    gap.add_samples(["a", "b", "c"], None)
    gap.add("policy", "with ego status", _pred(batches[0], 1), batches[0], 1)
    with pytest.raises(ValueError, match="numbered"):
        gap.build()


def test_paired_bootstrap_of_identical_shifted_and_seed_varying_rows():
    refs = [_errors(50, s) for s in range(3)]
    same = paired_bootstrap(refs, refs, resamples=300)
    assert all(v == (0.0, (0.0, 0.0)) for per in same.values() for v in per.values())
    shifted = [SampleErrors(e.l2_m + 0.25, e.collision) for e in refs]
    diff = paired_bootstrap(shifted, refs, resamples=300)
    for protocol, per in diff.items():
        for key, (d, (lo, hi)) in per.items():
            expected = 0.25 if key.startswith("L2") else 0.0
            assert d == pytest.approx(expected) and lo == pytest.approx(expected) and hi == pytest.approx(expected)
    # a difference that is the same for every sample but differs between seeds (0, 0, 3 m): the interval comes
    # from resampling the seeds alone; the seed mean of 3 draws is 3 with probability 1/27 > 2.5 %, 0 with 8/27
    seeded = [SampleErrors(e.l2_m + d, e.collision) for e, d in zip(refs, (0.0, 0.0, 3.0))]
    d, (lo, hi) = paired_bootstrap(seeded, refs, resamples=2000)["uniad"]["L2_avg"]
    assert d == pytest.approx(1.0) and lo == pytest.approx(0.0, abs=1e-12) and hi == pytest.approx(3.0)


def test_paired_bootstrap_matches_scipys_paired_percentile_bootstrap():
    ref = _errors(300, 5)
    row = SampleErrors(ref.l2_m * 0.8 + np.abs(np.random.default_rng(6).normal(0, 0.5, ref.l2_m.shape)), ref.collision)
    ours = paired_bootstrap([row], [ref], resamples=20000, seed=1)["uniad"]["L2_2s"]
    a, b = row.l2_m[:, 3], ref.l2_m[:, 3]
    ci = stats.bootstrap((a, b), lambda x, y: np.mean(x - y), paired=True, method="percentile", n_resamples=20000,
                         random_state=2, confidence_level=0.95).confidence_interval
    width = ci.high - ci.low
    assert ours[0] == pytest.approx(np.mean(a - b), abs=1e-12)
    assert abs(ours[1][0] - ci.low) < 0.03 * width and abs(ours[1][1] - ci.high) < 0.03 * width
    # paired is narrower than the two rows' own intervals would suggest: the samples' shared difficulty cancels
    unpaired = bootstrap_interval(row, 20000)["uniad"]["L2_2s"]
    assert _width(ours[1]) < 0.5 * _width(unpaired)
    with pytest.raises(ValueError, match="same seeds"):
        paired_bootstrap([row, row], [ref])


def _width(interval):
    return interval[1] - interval[0]


def test_collisions_are_scored_against_collision_occupancy_where_the_data_has_one():
    # An obstacle only the collision check knows (the positive-control world's debris): in the grid
    # collision_occupancy holds, absent from occupancy (P's target). One sample, GT standing still at the origin,
    # a plan 6 m straight ahead at every step: its ego box covers y 4.5-8.6 m, x -0.9-0.9 m.
    batch = {"ego_fut_traj": torch.zeros(1, 6, 2), "ego_fut_mask": torch.ones(1, 6, dtype=torch.bool),
             "occupancy": torch.zeros(1, 6, 200, 200, dtype=torch.uint8)}
    plan = torch.tensor([[[0.0, 6.0]] * 6])
    debris = batch["occupancy"].clone()
    debris[:, 2:, 112, 100] = 1  # the cell at x 0.25 m, y 6.25 m, from the third step on
    scored = {}
    for name, extra in (("plain", {}), ("debris", {"collision_occupancy": debris})):
        builder = EvaluationBuilder()
        builder.add_samples(["t0"], None)
        builder.add("policy", "with ego status", plan, {**batch, **extra})
        scored[name] = builder.build().errors["policy"]["with ego status"].collision[0]
    np.testing.assert_array_equal(scored["plain"], np.zeros(6))
    np.testing.assert_array_equal(scored["debris"], [0, 0, 1, 1, 1, 1])
