"""Why the oracle row cannot beat no_geometry on the positive-control world (issue #29): is the debris in the
tokens A reads, does A look at G, and do its plans follow G?

Usage: python benchmarks/positive_control_probe.py --oracle RUN_DIR [--reference RUN_DIR]
       [--parts counts,probe,attention,plans,driveon]
RUN_DIR is an ablation run (``OUT/seed_0/privileged_geometry``), its newest last.ckpt evaluated on its EMA
weights as `vlga test` does. Data: configs/positive_control.yaml (train split to fit, val split to score).

0. counts (no checkpoint needed: ``--parts counts`` alone runs without ``--oracle``): per split, the hazard
   samples (a constant-velocity plan hits the debris) and how many of them the ego status already shows
   braking (forward acceleration below BRAKING_MPS2): only the others need the scene.

1. probe: ridge regressions (linear kernel, centred, lambda by 4-fold cross-validation grouped by scene on the
   train split) from each token set to the debris's longitudinal distance and near-side lateral offset (m,
   LIDAR_TOP, samples with debris 0-40 m ahead) and to the hazard label (a constant-velocity plan hits the
   debris). Token sets: the values (what attention mixes) A reads of U, P and G at each MoT layer, G's input
   tokens, the ego status alone (the control: no scene) and the GT pointmap averaged over each G token's
   pixels. Scored on val: R^2 and AUC.
2. attention: the share of A's attention mass (mean over heads, A's tokens, sampling steps and val samples) on
   each expert's keys (U's image tokens also apart), against that expert's share of the keys A sees.
3. plans: on the val hazard samples, collisions of the plan with GT ego status (keyed noise, seed 0) and the
   mean waypoint shift when the cameras and pointmap come from another hazard sample (ego status, past and
   command kept) and, for the oracle, when only G's pointmap does or G's pointmap is empty.
4. driveon (the swap check a positive control needs beside its collision gain): each val hazard sample planned
   again with the cameras and pointmap of a val sample whose GT drives on (travels at least DRIVE_ON_SHARE of
   the constant-velocity distance in 3 s; drawn at random, seed 0), its own ego status, past and command kept,
   the same keyed noise. An A that reads the debris plans farther with the clear scene: the planned travel
   (path length, m) with the own and the swapped scene, the GT's, the mean waypoint shift and the collisions.
Ends with ``RESULT key=value ...``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from vlga.checkpoints import load_policy
from vlga.config import read_yaml
from vlga.conventions.bev import OCC_CELL_M, OCC_LOWER_BOUND_M
from vlga.data.collate import collate_samples
from vlga.data.datamodule import NuScenesDataModule
from vlga.metrics.baselines import constant_velocity_plan
from vlga.metrics.planning import planning_errors
from vlga.metrics.sampler_noise import keyed_noise
from vlga.mot import attention as mot_attention

ROOT = Path(__file__).resolve().parents[1]
WORLD = ROOT / "configs/positive_control.yaml"
#: Debris farther ahead is left out of the distance / offset regressions (the hazard label keeps all).
AHEAD_M = 40.0
LAMBDAS = 10.0 ** np.arange(-3, 5)
#: What U, P and G read of the scene; the plans' "scene" variant takes them from another sample.
#: Forward acceleration (m/s^2, LIDAR_TOP +y) below which the ego status shows braking.
BRAKING_MPS2 = -0.5
#: A val sample "drives on" when its GT travels at least this share of the constant-velocity distance in 3 s.
DRIVE_ON_SHARE = 0.9
SCENE_KEYS = ("images", "pointmap", "pointmap_valid", "intrinsics", "cam_to_lidar")


def policy_of(run_dir: Path):
    """The run's newest last.ckpt, its EMA weights in (what `vlga test` scores: `Checkpoint.read` prefers them)."""
    return load_policy(run_dir).eval()


def datasets():
    data = read_yaml(WORLD)["data"]
    dm = NuScenesDataModule(synth=data["synth"], collision_categories=data["collision_categories"])
    return dm.make_dataset("train"), dm.make_dataset("val")


def debris_grid(batch) -> torch.Tensor:
    """(B, T, 200, 200) bool: the cells the collision check counts and UniAD's occupancy does not (debris)."""
    return (batch["collision_occupancy"] == 1) & (batch["occupancy"] == 0)


def targets(batch) -> dict[str, np.ndarray]:
    """Per sample: distance (m, +y forward) to the nearest debris cell ahead, the near-side lateral offset
    (m, of the debris cell nearest the ego's centre line, +x right; both NaN without debris 0-AHEAD_M ahead)
    and hazard (1.0 where a constant-velocity plan hits the debris)."""
    grid = debris_grid(batch)
    now = grid[:, 0].numpy()
    dist, lateral = np.full(len(now), np.nan), np.full(len(now), np.nan)
    for i, cells in enumerate(now):
        rows, cols = np.nonzero(cells)  # rasterize_occupancy: row = y cell, column = x cell
        y = rows * OCC_CELL_M + OCC_LOWER_BOUND_M
        x = cols * OCC_CELL_M + OCC_LOWER_BOUND_M
        ahead = (y > 0) & (y < AHEAD_M)
        if ahead.any():
            dist[i] = y[ahead].min()
            lateral[i] = x[ahead][np.abs(x[ahead]).argmin()]
    cv = constant_velocity_plan(batch["ego_velocity"].float())
    _, col = planning_errors(cv, batch["ego_fut_traj"], batch["ego_fut_mask"], grid.to(torch.uint8))
    return {"distance_m": dist, "lateral_m": lateral, "hazard": col.any(dim=1).numpy().astype(float)}


def model_batch(policy, samples):
    batch = policy.processor()(collate_samples(samples))
    batch["images"] = batch["images"].to(torch.float32).div_(255.0)
    return batch


@torch.no_grad()
def features(policy, batch) -> dict[str, np.ndarray]:
    """Token sets per sample, flattened: ``<expert> v<layer>`` (the values A attends over; U's image tokens
    only) and their mean over tokens, ``ego status`` (no scene: the control), ``geometry tokens`` (G's input
    stream) and ``pointmap per G token`` (GT xyz and validity averaged over each token's pixels)."""
    others = [n for n in policy.mot.closure({policy.config.planner}) if n != policy.config.planner]
    prefix, result = policy._encode(others, batch)
    owner = prefix.meta.expert
    out = {}
    for name in others:
        keep = owner == policy.mot.names.index(name)
        if name == "understanding":  # its image tokens (the prompt's length varies from batch to batch)
            visual = result.streams[name].extras["visual_mask"].bool()
            keep = keep & F.pad(visual, (0, keep.shape[1] - visual.shape[1]))
        count = int(keep[0].sum())
        for layer, values in enumerate(prefix.values):
            picked = values.transpose(1, 2)[keep].reshape(len(keep), count, -1)  # (B, tokens, Hkv * Dh)
            out[f"{name} v{layer}"] = picked.flatten(1).numpy()
            # What A reads when its attention is uniform over the expert's keys: their mean value.
            out[f"{name} v{layer} mean"] = picked.mean(1).numpy()
    # The control: what A's status token holds (ego velocity, acceleration, yaw rate), no scene at all.
    out["ego status"] = torch.cat([batch["ego_velocity"], batch["ego_accel"], batch["ego_yaw_rate"][:, None]],
                                  1).float().numpy()
    if "geometry" in others:
        out["geometry tokens"] = result.streams["geometry"].tokens.flatten(1).numpy()
        stride = policy.experts["geometry"].stride_px
        valid = batch["pointmap_valid"].float()
        points = torch.cat([batch["pointmap"].float() * valid[..., None], valid[..., None]], dim=-1)
        b, v, h, w, c = points.shape
        pooled = F.avg_pool2d(points.permute(0, 1, 4, 2, 3).reshape(b * v, c, h, w), stride)
        out["pointmap per G token"] = pooled.reshape(b, -1).numpy()
    return out


def collect(policy, dataset, batch_size: int = 16):
    feats, tgts, scenes = {}, {}, []
    for start in range(0, len(dataset), batch_size):
        samples = [dataset[i] for i in range(start, min(start + batch_size, len(dataset)))]
        batch = model_batch(policy, samples)
        for k, v in features(policy, batch).items():
            feats.setdefault(k, []).append(v)
        for k, v in targets(batch).items():
            tgts.setdefault(k, []).append(v)
        scenes += list(batch["scene_token"])
    return ({k: np.concatenate(v) for k, v in feats.items()}, {k: np.concatenate(v) for k, v in tgts.items()},
            np.array(scenes))


def ridge_fit(gram: np.ndarray, y: np.ndarray, lam: float) -> np.ndarray:
    """Dual ridge on a centred linear kernel: alpha = (K + lam * mean(diag K) * I)^-1 y."""
    scale = max(float(np.mean(np.diag(gram))), 1e-12)
    return np.linalg.solve(gram + lam * scale * np.eye(len(gram)), y)


def auc(score: np.ndarray, label: np.ndarray) -> float:
    pos, neg = score[label > 0.5], score[label <= 0.5]
    if not len(pos) or not len(neg):
        return float("nan")
    return float((pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean())


def probe(x_tr, y_tr, groups, x_va, y_va, classify: bool) -> float:
    """Val R^2 (regression) or AUC (classify) of the ridge probe, lambda chosen by grouped 4-fold CV."""
    mean, ymean = x_tr.mean(0), y_tr.mean()
    x_tr, x_va = x_tr - mean, x_va - mean
    folds = np.unique(groups)
    fold_of = {g: i % 4 for i, g in enumerate(folds)}
    fold = np.array([fold_of[g] for g in groups])
    gram = x_tr @ x_tr.T

    def score(pred, y):
        return auc(pred, y) if classify else 1.0 - np.mean((pred - y) ** 2) / np.var(y)

    best, best_lam = -np.inf, LAMBDAS[0]
    for lam in LAMBDAS:
        cv = []
        for f in range(4):
            tr, te = fold != f, fold == f
            alpha = ridge_fit(gram[np.ix_(tr, tr)], y_tr[tr] - y_tr[tr].mean(), lam)
            cv.append(score(gram[np.ix_(te, tr)] @ alpha + y_tr[tr].mean(), y_tr[te]))
        if np.nanmean(cv) > best:
            best, best_lam = np.nanmean(cv), lam
    alpha = ridge_fit(gram, y_tr - ymean, best_lam)
    return float(score(x_va @ (x_tr.T @ alpha) + ymean, y_va))


def run_probe(policy, train, val, out: dict) -> None:
    """The probe table: every token set of ``policy`` against the three targets."""
    f_tr, t_tr, g_tr = collect(policy, train)
    f_va, t_va, _ = collect(policy, val)
    print(f"train {len(g_tr)} samples ({int(t_tr['hazard'].sum())} hazard, "
          f"{int(np.isfinite(t_tr['distance_m']).sum())} with debris ahead); val {len(t_va['hazard'])} "
          f"({int(t_va['hazard'].sum())} hazard, {int(np.isfinite(t_va['distance_m']).sum())} with debris "
          "ahead)")
    sets = dict(f_tr)

    def layers(expert):
        return [k for k in sets if k.startswith(f"{expert} v") and not k.endswith("mean")]

    combos = {"U+P values (all layers)": layers("understanding") + layers("perception")}
    if layers("geometry"):
        combos["U+P+G values (all layers)"] = combos["U+P values (all layers)"] + layers("geometry")
    print("| token set | dims | distance R^2 | lateral R^2 | hazard AUC |\n|---|---|---|---|---|")
    for name in [*sets, *combos]:
        keys = combos.get(name, [name])
        x_tr = np.concatenate([f_tr[k] for k in keys], 1).astype(np.float64)
        x_va = np.concatenate([f_va[k] for k in keys], 1).astype(np.float64)
        row = []
        for target in ("distance_m", "lateral_m", "hazard"):
            m_tr, m_va = np.isfinite(t_tr[target]), np.isfinite(t_va[target])
            row.append(probe(x_tr[m_tr], t_tr[target][m_tr], g_tr[m_tr], x_va[m_va], t_va[target][m_va],
                             classify=target == "hazard"))
        print(f"| {name} | {x_tr.shape[1]} | {row[0]:.2f} | {row[1]:.2f} | {row[2]:.2f} |", flush=True)
        out[f"probe_{name.replace(' ', '_').replace('+', '').replace('(', '').replace(')', '')}"] = \
            f"{row[0]:.2f}/{row[1]:.2f}/{row[2]:.2f}"


def status_brakes(batch) -> np.ndarray:
    """(B,) bool: the ego status shows braking (forward acceleration below BRAKING_MPS2)."""
    return batch["ego_accel"][:, 1].float().numpy() < BRAKING_MPS2


def drives_on(batch) -> np.ndarray:
    """(B,) bool: the sample's whole 3 s GT future is known, it moves (above 1 m/s) and its GT travels at least
    DRIVE_ON_SHARE of the constant-velocity distance."""
    speed = batch["ego_velocity"].float().norm(dim=-1)
    gt = travel_m(batch["ego_fut_traj"].float())
    cv = travel_m(constant_velocity_plan(batch["ego_velocity"].float()))
    full = batch["ego_fut_mask"].bool().all(dim=1)
    return (full & (speed > 1.0) & (gt >= DRIVE_ON_SHARE * cv)).numpy()


def travel_m(traj: torch.Tensor) -> torch.Tensor:
    """(B, T, 2) waypoints (m, ego frame, from the origin) -> (B,) path length (m)."""
    steps = torch.diff(traj, dim=1, prepend=torch.zeros_like(traj[:, :1]))
    return steps.norm(dim=-1).sum(dim=1)


def hazards(dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample of ``dataset``, in one pass over it: (N,) bool hazard (its constant-velocity plan hits the
    debris), (N,) bool whether its ego status shows braking and (N,) bool whether it drives on
    (:func:`drives_on`)."""
    hazard, braking, clear = [], [], []
    for start in range(0, len(dataset), 16):
        batch = collate_samples([dataset[i] for i in range(start, min(start + 16, len(dataset)))])
        hazard.append(targets(batch)["hazard"] > 0.5)
        braking.append(status_brakes(batch))
        clear.append(drives_on(batch))
    return np.concatenate(hazard), np.concatenate(braking), np.concatenate(clear)


def run_counts(splits: dict, out: dict) -> None:
    """Hazard samples per split, apart by whether the ego status already brakes."""
    for name, (hazard, braking, _) in splits.items():
        shown, blind = int((hazard & braking).sum()), int((hazard & ~braking).sum())
        print(f"{name}: {int(hazard.sum())} of {len(hazard)} samples are hazards, {shown} of them braking in the "
              f"ego status, {blind} not ({100 * blind / len(hazard):.1f} % of the split)")
        out[f"{name}_hazards"] = int(hazard.sum())
        out[f"{name}_hazards_status_blind"] = blind


@torch.no_grad()
def run_attention(policy, batch, out: dict, tag: str) -> None:
    """Mass of A's queries on each expert's keys during planning (explicit softmax of the same q, k, mask)."""
    others = [n for n in policy.mot.closure({policy.config.planner}) if n != policy.config.planner]
    _, result = policy._encode(others, batch)
    lengths = {n: result.streams[n].tokens.shape[1] for n in others}
    visual = None
    if "understanding" in others:
        visual = result.streams["understanding"].extras["visual_mask"].bool()
    mass = {n: [] for n in [*others, "action"]}
    mass["understanding image tokens"] = []
    original = mot_attention.AttentionPlan.__call__

    def recording(plan, q, k, v):
        if q.shape[2] < min(lengths.values()):  # a sampling step: A's queries over the whole prefix
            kk = k.repeat_interleave(q.shape[1] // k.shape[1], dim=1)
            logits = (q @ kk.transpose(-1, -2)) / q.shape[-1] ** 0.5
            w = logits.masked_fill(~plan.mask, float("-inf")).softmax(-1)
            start = 0
            for n in others:
                mass[n].append(float(w[..., start:start + lengths[n]].sum(-1).mean()))
                if n == "understanding":
                    on_image = w[..., :lengths[n]] * visual[:, None, None, :]
                    mass["understanding image tokens"].append(float(on_image.sum(-1).mean()))
                start += lengths[n]
            mass["action"].append(float(w[..., start:].sum(-1).mean()))
        return original(plan, q, k, v)

    mot_attention.AttentionPlan.__call__ = recording
    try:
        b = dict(batch, action_noise=keyed_noise(0, batch["sample_token"], 0))
        policy.plan(b, ego_status_source="gt")
    finally:
        mot_attention.AttentionPlan.__call__ = original
    valid = {n: result.streams[n].valid.sum(1).float().mean().item() for n in others}
    planner = policy.experts[policy.config.planner]
    valid["action"] = float(planner.tokens.num_condition_tokens + planner.config.num_future_steps)
    if visual is not None:
        valid["understanding image tokens"] = visual.sum(1).float().mean().item()
    seen = [*planner.sees, "action"]
    total = sum(valid[n] for n in seen)
    share = {n: np.mean(m) for n, m in mass.items()}
    print(f"{tag}: A's attention mass per expert (share of the valid keys): " +
          ", ".join(f"{n} {share[n]:.3f} ({valid[n] / total:.3f})" for n in share
                    if n in seen or (n.startswith("understanding") and "understanding" in seen)))
    if "geometry" in share:
        out[f"{tag}_attention_on_G"] = f"{share['geometry']:.3f}"
        out[f"{tag}_G_key_share"] = f"{valid['geometry'] / total:.3f}"
    if visual is not None:
        out[f"{tag}_attention_on_U_images"] = f"{share['understanding image tokens']:.3f}"


@torch.no_grad()
def run_plans(policy, batch, out: dict, tag: str) -> None:
    grid = debris_grid(batch).to(torch.uint8)
    noise = keyed_noise(0, batch["sample_token"], 0)
    perm = torch.roll(torch.arange(len(noise)), 7)
    # Another hazard sample's cameras (and pointmap), this sample's ego status, past and command.
    variants = {"gt": batch, "scene": dict(batch, **{k: batch[k][perm] for k in SCENE_KEYS})}
    if "geometry" in policy.experts:
        variants["shuffled"] = dict(batch, pointmap=batch["pointmap"][perm],
                                    pointmap_valid=batch["pointmap_valid"][perm])
        variants["empty"] = dict(batch, pointmap_valid=torch.zeros_like(batch["pointmap_valid"]))
    trajs = {}
    for name, b in variants.items():
        trajs[name] = policy.plan(dict(b, action_noise=noise), ego_status_source="gt")["trajectory"].float()
    _, col = planning_errors(trajs["gt"], batch["ego_fut_traj"], batch["ego_fut_mask"], grid)
    hits = int(col.any(1).sum())
    line = f"{tag}: {hits} of {len(noise)} hazard samples hit the debris"
    out[f"{tag}_hazard_hits"] = hits
    for name, what in (("scene", "another sample's cameras and pointmap"),
                       ("shuffled", "another sample's pointmap"), ("empty", "an empty pointmap")):
        if name in trajs:
            shift = float((trajs[name] - trajs["gt"]).norm(dim=-1).mean())
            line += f"; plan shift with {what} {100 * shift:.1f} cm"
            out[f"{tag}_shift_{name}_cm"] = f"{100 * shift:.1f}"
    print(line, flush=True)


@torch.no_grad()
def run_drive_on(policy, batch, clear, out: dict, tag: str) -> None:
    """Hazard samples ``batch`` planned with their own scene and with the scene of the drive-on samples
    ``clear`` (same length: one clear sample per hazard sample)."""
    grid = debris_grid(batch).to(torch.uint8)
    noise = keyed_noise(0, batch["sample_token"], 0)
    swapped = dict(batch, **{k: clear[k] for k in SCENE_KEYS})
    own = policy.plan(dict(batch, action_noise=noise), ego_status_source="gt")["trajectory"].float()
    other = policy.plan(dict(swapped, action_noise=noise), ego_status_source="gt")["trajectory"].float()
    hit_own, hit_other = (planning_errors(t, batch["ego_fut_traj"], batch["ego_fut_mask"], grid)[1].any(1)
                          for t in (own, other))
    gt_m, own_m, other_m = (travel_m(t) for t in (batch["ego_fut_traj"].float(), own, other))
    shift = float((other - own).norm(dim=-1).mean())
    print(f"{tag}: on {len(noise)} hazard samples, planned 3 s travel {float(own_m.mean()):.2f} m with their own "
          f"scene, {float(other_m.mean()):.2f} m with a drive-on sample's (GT {float(gt_m.mean()):.2f} m); plan "
          f"shift {100 * shift:.1f} cm; hits {int(hit_own.sum())} / {int(hit_other.sum())}", flush=True)
    brakes = torch.from_numpy(status_brakes(batch))
    for name, keep in (("braking in the status", brakes), ("status-blind", ~brakes)):
        if keep.any():
            print(f"{tag}:   {int(keep.sum())} {name}: planned {float(own_m[keep].mean()):.2f} m (GT "
                  f"{float(gt_m[keep].mean()):.2f} m), {int(hit_own[keep].sum())} hit", flush=True)
    out[f"{tag}_driveon_travel_gain_m"] = f"{float(other_m.mean() - own_m.mean()):.2f}"
    out[f"{tag}_driveon_shift_cm"] = f"{100 * shift:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--oracle", type=Path, help="a privileged_geometry run directory")
    parser.add_argument("--reference", type=Path,
                        help="a no_geometry run directory (attention and plans only)")
    parser.add_argument("--parts", default="counts,probe,attention,plans,driveon")
    args = parser.parse_args()
    torch.manual_seed(0)
    parts = set(args.parts.split(","))
    if parts - {"counts"} and args.oracle is None:
        parser.error("--oracle is needed for the parts probe, attention, plans and driveon")
    train, val = datasets()
    out: dict = {}
    val_hazard = hazards(val)
    if "counts" in parts:
        run_counts({"train": hazards(train), "val": val_hazard}, out)
    runs = {"oracle": policy_of(args.oracle)} if args.oracle else {}
    if args.reference:
        runs["reference"] = policy_of(args.reference)
    if "probe" in parts:
        run_probe(runs["oracle"], train, val, out)
    hazard = [int(i) for i in np.flatnonzero(val_hazard[0])]
    if "driveon" in parts:
        candidates = np.flatnonzero(val_hazard[2] & ~val_hazard[0])
        clear_idx = np.random.default_rng(0).choice(candidates, size=len(hazard))
        print(f"driveon: {len(candidates)} val samples drive on; one drawn per hazard sample (seed 0)")
    for tag, policy in runs.items():
        batch = model_batch(policy, [val[i] for i in hazard])
        if "driveon" in parts:
            run_drive_on(policy, batch, model_batch(policy, [val[int(i)] for i in clear_idx]), out, tag)
        if "attention" in parts:
            run_attention(policy, batch, out, tag)
        if "plans" in parts:
            run_plans(policy, batch, out, tag)
    print("RESULT " + " ".join(f"{k}={v}" for k, v in out.items()))


if __name__ == "__main__":
    main()
