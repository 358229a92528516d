"""Per-sample planning errors of the policy and the reference planners over one evaluation, and what `vlga test`
and `vlga ablate` report from them: the protocol metrics (PlanningMetrics' arithmetic), per scenario kind, the
mean and spread over seeds and over the policy's draws, bootstrap intervals over the samples, and paired
differences between two policies on the same samples.

``Results`` is the layout of planning_metrics.json: setting ("with ego status" / "without ego status") ->
protocol ("stp3" / "uniad") -> ``METRIC_KEYS`` (L2 in m, collision as a fraction).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from vlga.conventions.horizon import NUM_FUTURE_STEPS
from vlga.metrics.planning import PROTOCOLS, SETTINGS, planning_errors, read_out_horizons

#: The planners every evaluation scores on the same samples: the policy, and the two references it must beat
#: (its ego velocity held for 3 s; staying where it is).
PLANNERS = ("policy", "constant_velocity", "standing_still")
PLANNER_LABELS = {"policy": "policy", "constant_velocity": "constant velocity", "standing_still": "standing still"}
#: How the embedded synthetic set names a scene's kind in ``scene.description``.
SYNTHETIC_PREFIX = "synthetic "

Results = dict[str, dict[str, dict[str, float]]]


def scenario_kind(description: str | None) -> str | None:
    """The embedded set's scenario kind, ``"synthetic KIND"`` -> ``KIND``; None for any other description
    (real nuScenes' free text) or none."""
    if description and description.startswith(SYNTHETIC_PREFIX):
        return description[len(SYNTHETIC_PREFIX):].strip() or None
    return None


@dataclass(frozen=True)
class SampleErrors:
    """Per-sample terms of one planner in one setting: l2_m (N, 6) float64 metres, 0 at masked GT steps;
    collision (N, 6) float64, 1 where the plan collides and the GT does not (a fraction once seeds are averaged)."""

    l2_m: np.ndarray
    collision: np.ndarray

    def __len__(self) -> int:
        return len(self.l2_m)

    def take(self, index: np.ndarray | Sequence[int]) -> SampleErrors:
        index = np.asarray(index, dtype=np.int64)
        return SampleErrors(self.l2_m[index], self.collision[index])

    def metrics(self) -> dict[str, dict[str, float]]:
        """protocol -> METRIC_KEYS, as PlanningMetrics computes them over the same samples."""
        if not len(self):
            raise ValueError("no samples to score")
        per_step = {"L2": self.l2_m.mean(axis=0), "col": self.collision.mean(axis=0)}
        return {protocol: {f"{name}_{h}": float(v)
                           for name, steps in per_step.items()
                           for h, v in read_out_horizons(torch.from_numpy(steps), protocol).items()}
                for protocol in ("stp3", "uniad")}

    @staticmethod
    def mean(runs: Sequence[SampleErrors]) -> SampleErrors:
        """Sample-wise mean over runs on the same samples (seeds); its metrics are the mean of theirs."""
        return SampleErrors(np.mean([r.l2_m for r in runs], axis=0), np.mean([r.collision for r in runs], axis=0))


@dataclass
class Evaluation:
    """One evaluation: its samples (tokens, scenario kinds, None where unknown) and, per planner and setting,
    the errors over them in that order. ``policy_draws``: where the policy planned each sample K > 1 times
    (independent initial noises), setting -> its K draws' errors; ``errors["policy"]`` is then their
    sample-wise mean, whose metrics are the mean of the draws' metrics (the read-outs are linear). Empty: one
    draw."""

    sample_tokens: list[str]
    kinds: list[str | None]
    errors: dict[str, dict[str, SampleErrors]] = field(default_factory=dict)
    policy_draws: dict[str, list[SampleErrors]] = field(default_factory=dict)

    def results(self, planner: str = "policy") -> Results:
        return {setting: errors.metrics() for setting, errors in self._settings(planner).items()}

    @property
    def draws(self) -> int:
        """How many times the policy planned each sample."""
        return len(next(iter(self.policy_draws.values()))) if self.policy_draws else 1

    def draw_results(self) -> list[Results]:
        """The policy's Results of each draw alone, in draw order (one entry, ``results("policy")``, for one draw)."""
        if not self.policy_draws:
            return [self.results("policy")]
        return [{s: self.policy_draws[s][k].metrics() for s in SETTINGS if s in self.policy_draws}
                for k in range(self.draws)]

    def per_kind(self, planner: str = "policy") -> dict[str, Results] | None:
        """kind -> Results over that kind's samples, kinds sorted; None when no sample has a kind."""
        groups = kind_groups(self.kinds)
        if not groups:
            return None
        return {kind: {setting: errors.take(index).metrics() for setting, errors in self._settings(planner).items()}
                for kind, index in groups.items()}

    def _settings(self, planner: str) -> dict[str, SampleErrors]:
        if planner not in self.errors:
            raise ValueError(f"evaluation has no planner {planner!r} (has {', '.join(self.errors)})")
        return {s: self.errors[planner][s] for s in SETTINGS if s in self.errors[planner]}

    def aligned_to(self, tokens: Sequence[str]) -> Evaluation:
        """The same evaluation with samples in ``tokens``' order; raises unless both hold the same samples."""
        position = {t: i for i, t in enumerate(self.sample_tokens)}
        if len(position) != len(tokens) or set(position) != set(tokens):
            raise ValueError("evaluations were run on different samples; they cannot be compared")
        index = np.array([position[t] for t in tokens], dtype=np.int64)
        return Evaluation(list(tokens), [self.kinds[i] for i in index],
                          {p: {s: e.take(index) for s, e in per.items()} for p, per in self.errors.items()},
                          {s: [e.take(index) for e in draws] for s, draws in self.policy_draws.items()})

    def to_json(self) -> dict:
        """planning_samples.json: tokens, kinds, ``errors`` (planner -> setting -> L2_m, collision, each (N, 6)),
        and ``policy_draws`` (setting -> K of the same) where the policy planned each sample K > 1 times."""
        document = {"sample_token": self.sample_tokens, "kind": self.kinds,
                    "errors": {p: {s: _errors_json(e) for s, e in per.items()} for p, per in self.errors.items()}}
        if self.policy_draws:
            document["policy_draws"] = {s: [_errors_json(e) for e in draws] for s, draws in self.policy_draws.items()}
        return document

    @classmethod
    def from_json(cls, data: Mapping) -> Evaluation:
        errors = {p: {s: _errors_from_json(e) for s, e in per.items()} for p, per in data["errors"].items()}
        draws = {s: [_errors_from_json(e) for e in per] for s, per in data.get("policy_draws", {}).items()}
        return cls(list(data["sample_token"]), list(data["kind"]), errors, draws)


def _errors_json(errors: SampleErrors) -> dict:
    return {"L2_m": errors.l2_m.tolist(), "collision": errors.collision.tolist()}


def _errors_from_json(data: Mapping) -> SampleErrors:
    return SampleErrors(np.asarray(data["L2_m"], dtype=np.float64).reshape(-1, NUM_FUTURE_STEPS),
                        np.asarray(data["collision"], dtype=np.float64).reshape(-1, NUM_FUTURE_STEPS))


def kind_groups(kinds: Sequence[str | None]) -> dict[str, np.ndarray]:
    """kind -> indices of its samples, kinds sorted; samples without a kind are in no group."""
    groups: dict[str, list[int]] = {}
    for i, kind in enumerate(kinds):
        if kind is not None:
            groups.setdefault(kind, []).append(i)
    return {kind: np.array(groups[kind], dtype=np.int64) for kind in sorted(groups)}


class EvaluationBuilder:
    """Collects an evaluation batch by batch: ``add_samples`` once per batch, ``add`` per planner, setting and,
    for the policy, draw."""

    def __init__(self) -> None:
        self.tokens: list[str] = []
        self.kinds: list[str | None] = []
        self._parts: dict[tuple[str, str, int], list[tuple[torch.Tensor, torch.Tensor]]] = {}

    def add_samples(self, sample_tokens: Sequence[str], descriptions: Sequence[str | None] | None) -> None:
        self.tokens.extend(sample_tokens)
        self.kinds.extend(scenario_kind(d) for d in (descriptions or [None] * len(sample_tokens)))

    def add(self, planner: str, setting: str, pred_traj: torch.Tensor, batch: Mapping, draw: int = 0) -> None:
        """Score (B, 6, 2) m planned waypoints against the batch's GT future and occupancy (its
        ``collision_occupancy`` where the data adds obstacles P has no target for); ``draw``: which of the
        policy's plans of these samples (the reference planners are deterministic: draw 0 only)."""
        if planner not in PLANNERS or setting not in SETTINGS:
            raise ValueError(f"unknown planner {planner!r} or setting {setting!r}")
        if draw < 0 or (draw and planner != "policy"):
            raise ValueError(f"draw {draw}: only the policy is sampled, with draws 0, 1, ...")
        l2_m, collision = planning_errors(pred_traj.float(), batch["ego_fut_traj"], batch["ego_fut_mask"],
                                          batch.get("collision_occupancy", batch["occupancy"]))
        self._parts.setdefault((planner, setting, draw), []).append((l2_m.cpu(), collision.cpu()))

    def build(self) -> Evaluation:
        scored = {key: SampleErrors(torch.cat([a for a, _ in parts]).numpy(), torch.cat([b for _, b in parts]).numpy())
                  for key, parts in self._parts.items()}
        for e in scored.values():
            if len(e) != len(self.tokens):
                raise ValueError(f"{len(e)} scored samples but {len(self.tokens)} recorded")
        errors: dict[str, dict[str, SampleErrors]] = {}
        draws: dict[str, list[SampleErrors]] = {}
        for planner, setting in dict.fromkeys((p, s) for p, s, _ in scored):
            count = sum(1 for p, s, _ in scored if (p, s) == (planner, setting))
            if any((planner, setting, k) not in scored for k in range(count)):
                raise ValueError(f"{planner}, {setting}: draws are not numbered 0..{count - 1}")
            per_draw = [scored[planner, setting, k] for k in range(count)]
            errors.setdefault(planner, {})[setting] = per_draw[0] if count == 1 else SampleErrors.mean(per_draw)
            if count > 1:
                draws[setting] = per_draw
        if len({len(d) for d in draws.values()}) > 1 or (draws and len(draws) != len(errors["policy"])):
            raise ValueError("the policy was sampled a different number of times per setting")
        return Evaluation(list(self.tokens), list(self.kinds), errors, draws)


def merge(parts: Sequence[Evaluation]) -> Evaluation:
    """Evaluations of disjoint sample sets (DDP ranks) as one, a sample seen twice (a padded sampler) once."""
    tokens, kinds, rows, draw_rows = [], [], {}, {}
    seen: set[str] = set()
    for part in parts:
        for i, token in enumerate(part.sample_tokens):
            if token in seen:
                continue
            seen.add(token)
            tokens.append(token)
            kinds.append(part.kinds[i])
            for p, per in part.errors.items():
                for s, e in per.items():
                    rows.setdefault(p, {}).setdefault(s, []).append((e.l2_m[i], e.collision[i]))
            for s, draws in part.policy_draws.items():
                for k, e in enumerate(draws):
                    draw_rows.setdefault(s, {}).setdefault(k, []).append((e.l2_m[i], e.collision[i]))
    errors = {p: {s: _stacked(r) for s, r in per.items()} for p, per in rows.items()}
    draws = {s: [_stacked(per[k]) for k in sorted(per)] for s, per in draw_rows.items()}
    return Evaluation(tokens, kinds, errors, draws)


def _stacked(rows: Sequence[tuple[np.ndarray, np.ndarray]]) -> SampleErrors:
    return SampleErrors(np.stack([a for a, _ in rows]), np.stack([b for _, b in rows]))


def mean_and_std(runs: Sequence[Results]) -> tuple[Results, Results]:
    """Leaf-wise mean and sample standard deviation (ddof 1; 0 for a single run) over runs' Results."""
    if not runs:
        raise ValueError("no runs to average")
    first = runs[0]
    mean: Results = {}
    std: Results = {}
    for setting, per in first.items():
        mean[setting], std[setting] = {}, {}
        for protocol, metrics in per.items():
            values = {k: np.array([r[setting][protocol][k] for r in runs]) for k in metrics}
            mean[setting][protocol] = {k: float(v.mean()) for k, v in values.items()}
            std[setting][protocol] = {k: float(v.std(ddof=1)) if len(v) > 1 else 0.0 for k, v in values.items()}
    return mean, std


def _read_out_matrix(protocol: str) -> tuple[list[str], np.ndarray]:
    """The protocol's read-out as a linear map of the 6 per-step means: (horizon names, (4, 6) matrix)."""
    columns = [read_out_horizons(torch.eye(NUM_FUTURE_STEPS, dtype=torch.float64)[i], protocol)
               for i in range(NUM_FUTURE_STEPS)]
    names = list(columns[0])
    return names, np.array([[float(c[h]) for c in columns] for h in names])


def bootstrap_interval(errors: SampleErrors, resamples: int = 2000, level: float = 0.95,
                       seed: int = 0) -> dict[str, dict[str, tuple[float, float]]]:
    """Percentile bootstrap over samples: protocol -> metric -> (low, high) of the central ``level`` interval
    of the metric over ``resamples`` resamplings (with replacement, N of N) of the samples."""
    n = len(errors)
    if n == 0 or resamples < 1 or not 0 < level < 1:
        raise ValueError("bootstrap needs samples, resamples >= 1 and 0 < level < 1")
    rng = np.random.default_rng(seed)
    counts = np.stack([np.bincount(rng.integers(0, n, n), minlength=n) for _ in range(resamples)]).astype(np.float64)
    per_step = {"L2": counts @ errors.l2_m / n, "col": counts @ errors.collision / n}  # (resamples, 6)
    quantiles = [(1 - level) / 2, (1 + level) / 2]
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for protocol in PROTOCOLS[::-1]:  # stp3 first, as in the tables
        horizons, matrix = _read_out_matrix(protocol)
        out[protocol] = {}
        for name, steps in per_step.items():
            low, high = np.quantile(steps @ matrix.T, quantiles, axis=0)
            out[protocol].update({f"{name}_{h}": (float(lo), float(hi)) for h, lo, hi in zip(horizons, low, high)})
    return out


def paired_bootstrap(rows: Sequence[SampleErrors], references: Sequence[SampleErrors], resamples: int = 2000,
                     level: float = 0.95, seed: int = 0) -> dict[str, dict[str, tuple[float, tuple[float, float]]]]:
    """The difference row - reference of every metric of the seed mean, with a paired percentile bootstrap
    interval: protocol -> metric -> (difference, (low, high)).

    ``rows[s]`` and ``references[s]`` are the errors of one seed ``s`` on the same samples in the same order.
    Each resampling draws S of the S seeds and, independently, N of the N samples (with replacement) and
    takes both sides at the same seeds and samples, so what the two share (a hard sample, a seed's data order)
    cancels in the difference. The metrics are linear in the per-sample errors, so a resampling's difference is
    the read-out of the resampled mean of the per-sample differences."""
    if len(rows) != len(references) or not rows:
        raise ValueError(f"paired bootstrap needs the same seeds on both sides, got {len(rows)} and {len(references)}")
    n = len(rows[0])
    if n == 0 or any(len(e) != n for e in [*rows, *references]) or resamples < 1 or not 0 < level < 1:
        raise ValueError("paired bootstrap needs the same samples on both sides, resamples >= 1 and 0 < level < 1")
    seeds = len(rows)
    rng = np.random.default_rng(seed)
    seed_counts = np.stack([np.bincount(rng.integers(0, seeds, seeds), minlength=seeds) for _ in range(resamples)])
    sample_counts = np.stack([np.bincount(rng.integers(0, n, n), minlength=n) for _ in range(resamples)])
    diffs = {"L2": np.stack([r.l2_m - f.l2_m for r, f in zip(rows, references)]),  # (S, N, 6)
             "col": np.stack([r.collision - f.collision for r, f in zip(rows, references)])}
    quantiles = [(1 - level) / 2, (1 + level) / 2]
    out: dict[str, dict[str, tuple[float, tuple[float, float]]]] = {}
    for protocol in PROTOCOLS[::-1]:  # stp3 first, as in the tables
        horizons, matrix = _read_out_matrix(protocol)
        out[protocol] = {}
        for name, d in diffs.items():
            point = matrix @ d.mean(axis=(0, 1))
            per_seed = np.einsum("rn,snk->rsk", sample_counts.astype(np.float64), d)  # (R, S, 6) sample sums
            steps = np.einsum("rs,rsk->rk", seed_counts.astype(np.float64), per_seed) / (seeds * n)
            low, high = np.quantile(steps @ matrix.T, quantiles, axis=0)
            out[protocol].update({f"{name}_{h}": (float(p), (float(lo), float(hi)))
                                  for h, p, lo, hi in zip(horizons, point, low, high)})
    return out
