"""Is the geometry stage long enough (issue #29)? The decoded pointmap's error against a per-pixel baseline.

Usage: python benchmarks/pointmap_error.py --run RUN_DIR [--world YAML] [--samples N] [--batch-size B]
RUN_DIR is a stage's run directory (an ablation's ``OUT/seed_0/geometry``, or any directory with
version_*/checkpoints/last.ckpt), its newest last.ckpt on its EMA weights (what `vlga test` scores and what
the joint stage's ``init_from`` loads: the geometry stage's checkpoint is the joint stage's start).

G's pointmap decoder runs as in training (`VLGAPolicy.run` of the geometry expert and what it sees, U and P
as a frozen prefix; `GeometryExpert.decode_pointmap`) and is compared with what the pointmap loss supervises
(`GeometryExpert.pointmap_targets`: valid GT pixels in the loss's depth range, at the decoder's resolution),
in LIDAR_TOP metres. The baseline predicts each pixel (per camera) by its mean GT point over the same samples'
valid GT there: a decoder below it has learned more than the rig's average scene. The first N val samples
are consecutive keyframes of the first val scenes, and in the ego frame a static scene's ground and an
ego at rest repeat from keyframe to keyframe: the fewer scenes N spans, the harder the baseline is to beat.

Prints the Euclidean error's median and mean (m) and its median relative to the point's range (|err| / |gt|,
range from the LiDAR origin) for both, over all valid pixels and over those off the ground (GT more than
OFF_GROUND_M above LIDAR_TOP's nominal ground plane, z = -1.84 m: the obstacles; most valid pixels are road,
whose points under a fixed camera ray repeat in the ego frame), the decoder's confidence scale
b = softplus(logit) + b_floor (m, the loss's expected L1 residual) averaged over the valid pixels, and ends
with ``RESULT pointmap_median_err_m=... mean_gt_median_err_m=... ratio=... samples=...
off_ground_median_err_m=... off_ground_mean_gt_median_err_m=...`` (ratio = decoded median / baseline median
over all valid pixels; below 1 the decoder beats the baseline).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor

from vlga.checkpoints import latest_checkpoint, load_policy
from vlga.config import ConfigError, read_yaml
from vlga.data.collate import Collate
from vlga.data.datamodule import NuScenesDataModule
from vlga.viz.camera import NUSCENES_LIDAR_GROUND_Z_M

ROOT = Path(__file__).resolve().parents[1]
WORLD = ROOT / "configs/positive_control.yaml"
#: Height (m) above the nominal ground plane from which a GT point counts as off the ground (an obstacle).
OFF_GROUND_M = 0.3


def data_block(world: Path) -> dict:
    """The NuScenesDataModule arguments ``world`` names: its ``data`` mapping (an overlay), the file its
    ``data`` string names relative to it (a stage config: ``data/demo.yaml``) or that mapping's ``init_args``
    (a run's version_*/config.yaml); no ``data`` key: {} (the demo set)."""
    content = read_yaml(world)
    if not isinstance(content, dict):
        raise ConfigError(f"{world}: not a mapping of config keys")
    block = content.get("data") or {}
    if isinstance(block, str):
        world, block = world.parent / block, read_yaml(world.parent / block)
    if isinstance(block, dict) and "init_args" in block:
        block = block["init_args"]
    if not isinstance(block, dict):
        raise ConfigError(f"{world}: data must be a mapping of NuScenesDataModule arguments")
    return block


def data_module(world: Path) -> NuScenesDataModule:
    block = data_block(world)
    try:
        return NuScenesDataModule(**block)
    except TypeError as exc:  # an argument NuScenesDataModule does not take
        raise ConfigError(f"{world}: data: {exc}") from None


def pixel_errors(pred_m: Tensor, gt_m: Tensor, valid: Tensor) -> tuple[Tensor, Tensor]:
    """pred_m / gt_m (..., 3) m in one frame, valid (...) bool -> the valid pixels' Euclidean error (K,) m and
    that error over the GT point's range |gt| (K,) (the frame's origin: LIDAR_TOP's)."""
    err = (pred_m.float() - gt_m.float()).norm(dim=-1)[valid]
    # Valid GT lies at least the loss's minimum camera depth from the cameras, so |gt| > 0 in practice; the
    # clamp only keeps a degenerate point from dividing by zero.
    return err, err / gt_m.float().norm(dim=-1)[valid].clamp(min=1e-6)


def mean_gt(gt_m: Tensor, valid: Tensor) -> Tensor:
    """gt_m (N, V, H, W, 3), valid (N, V, H, W) -> (V, H, W, 3): each pixel's mean GT point over the samples
    valid there (0 where none is)."""
    weight = valid.float()[..., None]
    return (gt_m.float() * weight).sum(0) / weight.sum(0).clamp(min=1.0)


def off_ground(gt_m: Tensor, valid: Tensor) -> Tensor:
    """gt_m (..., 3) m LIDAR_TOP, valid (...) -> (K,) bool per valid pixel, in :func:`pixel_errors`' order:
    its GT lies more than OFF_GROUND_M above the nominal ground plane."""
    return gt_m[..., 2][valid] > NUSCENES_LIDAR_GROUND_Z_M + OFF_GROUND_M


def decode(policy, batch) -> dict[str, Tensor]:
    """G's decoded pointmap as the pointmap loss reads it: pointmap_xyz_m (B, V, h, w, 3) m LIDAR_TOP and
    pointmap_conf_logit (B, V, h, w)."""
    geometry = policy.experts["geometry"]
    result = policy.run(batch, {"geometry"})
    return geometry.decode_pointmap(result.outputs["geometry"]["hidden"], result.streams["geometry"])


@torch.no_grad()
def measure(policy, dm: NuScenesDataModule, dataset, samples: int, batch_size: int) -> dict[str, Tensor]:
    """Over the first ``samples`` of ``dataset``: per valid pixel the decoded and the mean-GT baseline's
    errors (m) and relative errors, the confidence scale b (m) and whether its GT is off the ground."""
    geometry = policy.experts["geometry"]
    collate = Collate((), policy.processor())  # the loaders' collate: items -> the policy's batch
    errs, rels, scales, gts, valids = [], [], [], [], []
    for start in range(0, samples, batch_size):
        items = [dataset[i] for i in range(start, min(start + batch_size, samples))]
        batch = dm.on_after_batch_transfer(collate(items), 0)  # uint8 images -> float [0, 1], as in training
        pred = decode(policy, batch)
        gt_m, valid = geometry.pointmap_targets(batch)
        err, rel = pixel_errors(pred["pointmap_xyz_m"], gt_m, valid)
        errs.append(err)
        rels.append(rel)
        scales.append(F.softplus(pred["pointmap_conf_logit"].float())[valid] + geometry.config.b_floor_m)
        gts.append(gt_m)
        valids.append(valid)
        print(f"  {min(start + batch_size, samples)} / {samples} samples", file=sys.stderr, flush=True)
    gt_m, valid = torch.cat(gts), torch.cat(valids)
    base_err, base_rel = pixel_errors(mean_gt(gt_m, valid).expand_as(gt_m), gt_m, valid)
    return {"err": torch.cat(errs), "rel": torch.cat(rels), "b": torch.cat(scales), "base_err": base_err,
            "base_rel": base_rel, "off_ground": off_ground(gt_m, valid)}


def summary(err: Tensor, rel: Tensor) -> tuple[float, float, float]:
    """(median, mean) of ``err`` and the median of ``rel``; NaN for no pixels."""
    if not len(err):
        return (float("nan"),) * 3
    return err.median().item(), err.mean().item(), rel.median().item()


def warn_if_other_world(run: Path, world: Path, dm: NuScenesDataModule) -> None:
    """A note on stderr when the run's own version_*/config.yaml trained on other data than ``world``'s."""
    config = latest_checkpoint(run).parent.parent / "config.yaml"
    if not config.is_file():
        return
    trained = data_module(config)
    pairs = (("synth", trained.synth, dm.synth), ("sample config", trained.config, dm.config),
             ("root", trained.root, dm.root))
    differ = [name for name, a, b in pairs if a != b]
    if differ:
        print(f"note: {config} trained on other data than {world} gives (data {', '.join(differ)} differ); "
              "measuring on the latter", file=sys.stderr)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.partition("\n\n")[2])
    parser.add_argument("--run", type=Path, required=True, help="a stage's run directory (or a .ckpt)")
    parser.add_argument("--world", type=Path, default=WORLD,
                        help="YAML whose data block gives the val samples: an overlay (default "
                             "configs/positive_control.yaml), a stage config (configs/geometry_stage.yaml: "
                             "the demo set) or a run's version_*/config.yaml (the data it trained on); "
                             "generated into $VLGA_CACHE on first use, as by any stage")
    parser.add_argument("--samples", type=int, help="the first N val samples (default: all)")
    parser.add_argument("--batch-size", type=int, default=8)
    args = parser.parse_args()
    try:
        if args.batch_size < 1 or (args.samples is not None and args.samples < 1):
            raise ConfigError("--samples and --batch-size must be >= 1")
        dm = data_module(args.world)
        try:
            policy = load_policy(args.run).eval()
        except LookupError as exc:  # a plug-in its checkpoint names is not registered (or was renamed)
            raise ConfigError(f"{args.run}: {exc}") from None
        if "geometry" not in policy.experts:
            raise ConfigError(f"{args.run}: its policy has no geometry expert (no pointmap decoder)")
        warn_if_other_world(args.run, args.world, dm)
        val = dm.make_dataset(dm.val_split)
        if args.samples is not None and args.samples > len(val):
            raise ConfigError(f"--samples {args.samples}: the val split of {args.world} has {len(val)}")
    except (ValueError, OSError) as exc:  # ConfigError, CheckpointError, unreadable files: one line
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    samples = args.samples or len(val)
    m = measure(policy, dm, val, samples, args.batch_size)
    if not len(m["err"]):
        raise SystemExit(f"error: the first {samples} val samples have no valid GT pixel")
    off = m["off_ground"]
    print(f"{args.run}: {samples} val samples of {args.world}, {len(off)} valid GT pixels, "
          f"{100 * off.float().mean().item():.1f} % of them off the ground")
    print("| pointmap | pixels | median error (m) | mean error (m) | median error / range |")
    print("|---|---|---|---|---|")
    medians = {}
    for pixels, keep in (("all", torch.ones_like(off)), ("off the ground", off)):
        for name, err, rel in (("decoded", m["err"], m["rel"]), ("baseline", m["base_err"], m["base_rel"])):
            medians[pixels, name], mean, rel_median = summary(err[keep], rel[keep])
            label = "decoded" if name == "decoded" else "per-pixel mean GT"
            print(f"| {label} | {pixels} | {medians[pixels, name]:.3f} | {mean:.3f} | {rel_median:.3f} |")
    print(f"decoder confidence scale b: mean {m['b'].mean().item():.3f} m over the valid pixels")
    med, base_med = medians["all", "decoded"], medians["all", "baseline"]
    ratio = med / base_med if base_med > 0 else float("inf")
    print(f"RESULT pointmap_median_err_m={med:.3f} mean_gt_median_err_m={base_med:.3f} ratio={ratio:.3g} "
          f"samples={samples} off_ground_median_err_m={medians['off the ground', 'decoded']:.3f} "
          f"off_ground_mean_gt_median_err_m={medians['off the ground', 'baseline']:.3f}")


if __name__ == "__main__":
    main()
