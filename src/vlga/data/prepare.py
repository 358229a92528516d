"""`vlga prepare`: raw nuScenes tables -> index.json, manifest.json and one safetensors file per keyframe."""

from __future__ import annotations

import json
import multiprocessing
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from vlga.atomic import atomic_write_bytes
from vlga.cli_args import ArgumentParser
from vlga.data.errors import DataError
from vlga.data.images import read_image
from vlga.data.nuscenes_source import nuscenes_builder
from vlga.data.sample import PreparedSample, SampleBuilder, SampleConfig
from vlga.data.store import decode_sample, file_sha256, write_sample
from vlga.data.tables import NuScenesTables

FORMAT_VERSION = 1
INDEX_FILE = "index.json"
MANIFEST_FILE = "manifest.json"
SAMPLES_DIR = "samples"


@dataclass(frozen=True)
class IndexEntry:
    """One keyframe of the prepared set: its tokens, split and file (relative to the prepared dir)."""

    sample_token: str
    scene_token: str
    split: str
    file: str


def build_index(tables: NuScenesTables, splits: Sequence[str]) -> list[IndexEntry]:
    """Keyframes of ``splits`` in scene-name then time order."""
    entries = []
    for split in splits:
        for scene in tables.split_scenes(split):
            for sample in tables.scene_samples(scene):
                entries.append(
                    IndexEntry(
                        sample["token"], scene["token"], split, f"{SAMPLES_DIR}/{sample['token']}.safetensors"
                    )
                )
    return entries


_WORKER: dict[str, object] = {}


def _prepare_one(args: tuple[str, str]) -> tuple[str, str, bool]:
    """(sample token, output path) -> (token, sha256, reused). Runs in a worker with ``_WORKER`` set."""
    token, path_str = args
    builder: SampleBuilder = _WORKER["builder"]  # type: ignore[assignment]
    config_json: str = _WORKER["config"]  # type: ignore[assignment]
    path = Path(path_str)
    if path.exists():
        try:
            existing = decode_sample(path.read_bytes(), path)
        except DataError:
            existing = None  # unreadable output of ours: rebuilt below, atomically replacing it
        if (
            existing
            and existing.meta.get("config") == config_json
            and existing.meta.get("sample_token") == token
        ):
            return token, file_sha256(path), True
    sample = builder.build(token)
    _check_images(builder.source.root, sample)
    sample.meta["config"] = config_json
    return token, write_sample(path, sample), False


def _check_images(root: Path, sample: PreparedSample) -> None:
    """Every camera image the sample names exists and decodes to the size its table states: found here,
    once, rather than by a training run hours later."""
    files, native = json.loads(sample.meta["image_files"]), json.loads(sample.meta["image_native_hw"])
    for file, hw in zip(files, native, strict=True):
        read_image(root / file, tuple(hw))


@dataclass(frozen=True)
class PrepareReport:
    """manifest: what manifest.json holds (a function of the input and config only); reused and seconds:
    this run's statistics, which go to the log."""

    manifest: dict
    reused: int
    seconds: float


def _claim_output(out: Path, manifest_head: dict, force: bool) -> None:
    """Make ``out`` ours to write: a new or empty directory, or a prepared one of the same input and config
    (resumed). Another prepared set, or any other directory, is replaced only with ``force``; its manifest
    goes first, so a half-replaced set never looks complete."""
    if out.exists() and not out.is_dir():
        raise DataError(f"{out}: --out names a file; give a directory")
    manifest_path = out / MANIFEST_FILE
    if manifest_path.is_file():
        try:
            old = json.loads(manifest_path.read_text())
        except json.JSONDecodeError:
            old = {}
        same = isinstance(old, dict) and all(old.get(k) == v for k, v in manifest_head.items())
        if not same and not force:
            raise DataError(f"{manifest_path}: {out} holds a prepared set of another input or config; "
                            f"choose another --out, or pass --force to replace it")
    elif out.is_dir() and any(out.iterdir()) and not (out / SAMPLES_DIR).is_dir() and not force:
        raise DataError(f"{out}: --out is a non-empty directory that vlga prepare did not write; choose "
                        f"another, or pass --force")
    else:
        return
    if force:
        manifest_path.unlink(missing_ok=True)
        (out / INDEX_FILE).unlink(missing_ok=True)


def _remove_stale_temporaries(directory: Path) -> None:
    """Temporary files a killed run left behind (atomic writes that never reached their rename)."""
    for tmp in directory.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def prepare(
    root: str | Path,
    version: str,
    out: str | Path,
    workers: int = 1,
    config: SampleConfig | None = None,
    splits: Sequence[str] | None = None,
    progress: bool = True,
    force: bool = False,
) -> PrepareReport:
    """Prepare every keyframe of ``splits`` (default: all the version defines).

    Resumable and kill-safe: a sample whose file exists, parses and was built with the same config is kept;
    writes are atomic and index.json and manifest.json are written last, so a rerun after a kill at any
    moment gives the bytes a clean run gives. Every file a sample needs is checked as it is built.
    """
    config = config or SampleConfig()
    out = Path(out)
    tables = NuScenesTables(root, version)
    splits = list(splits) if splits is not None else tables.split_names()
    entries = build_index(tables, splits)
    if not entries:
        raise DataError(f"{Path(root) / version}: no keyframes in splits {splits} (no splits.json and no "
                        f"official split for this version?)")
    head = {"format": FORMAT_VERSION, "root": str(Path(root).resolve()), "version": version,
            "config": json.loads(config.to_json())}
    _claim_output(out, head, force)
    (out / SAMPLES_DIR).mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(out)
    _remove_stale_temporaries(out / SAMPLES_DIR)
    _WORKER["builder"], _WORKER["config"] = nuscenes_builder(tables, config), config.to_json()
    jobs = [(e.sample_token, str(out / e.file)) for e in entries]
    start = time.perf_counter()
    checksums: dict[str, str] = {}
    reused = 0
    bar = tqdm(total=len(jobs), desc="prepare", unit="sample", disable=not progress, file=sys.stderr)
    try:
        if workers > 1:
            with multiprocessing.get_context("fork").Pool(workers) as pool:
                for token, sha, was_reused in pool.imap_unordered(_prepare_one, jobs, chunksize=4):
                    checksums[token], reused = sha, reused + was_reused
                    bar.update()
        else:
            for job in jobs:
                token, sha, was_reused = _prepare_one(job)
                checksums[token], reused = sha, reused + was_reused
                bar.update()
    finally:
        bar.close()
        _WORKER.clear()
    manifest = {
        **head,
        "counts": {
            "samples": len(entries),
            "scenes": len({e.scene_token for e in entries}),
            **{s: sum(e.split == s for e in entries) for s in splits},
        },
        "sha256": {e.file: checksums[e.sample_token] for e in entries},
    }
    atomic_write_bytes(out / INDEX_FILE, json.dumps([e.__dict__ for e in entries], indent=1).encode())
    atomic_write_bytes(out / MANIFEST_FILE, json.dumps(manifest, indent=1).encode())
    return PrepareReport(manifest, reused, round(time.perf_counter() - start, 3))


def load_prepared(prepared_dir: str | Path) -> tuple[list[IndexEntry], dict]:
    """Read a prepared directory's index and manifest; missing or malformed files raise DataError."""
    prepared_dir = Path(prepared_dir)
    out = []
    for name in (INDEX_FILE, MANIFEST_FILE):
        path = prepared_dir / name
        if not path.exists():
            raise DataError(f"{path}: missing; run `vlga prepare --out {prepared_dir}` first")
        try:
            out.append(json.loads(path.read_text()))
        except json.JSONDecodeError as exc:
            raise DataError(f"{path}: not valid JSON ({exc})") from None
    index, manifest = out
    if manifest.get("format") != FORMAT_VERSION:
        raise DataError(
            f"{prepared_dir / MANIFEST_FILE}: format {manifest.get('format')!r}, expected {FORMAT_VERSION}"
        )
    try:
        return [IndexEntry(**e) for e in index], manifest
    except TypeError as exc:
        raise DataError(f"{prepared_dir / INDEX_FILE}: malformed entry ({exc})") from None


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: ``vlga prepare --root R --version V --out DIR [--workers N] [--force]``."""
    parser = ArgumentParser(prog="vlga prepare", description=__doc__)
    parser.add_argument("--root", default=None, help="nuScenes root (default: the embedded demo set)")
    parser.add_argument("--version", default="v1.0-trainval")
    parser.add_argument("--out", required=True)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--num-sweeps", type=int, default=10)
    parser.add_argument("--image-size", type=int, nargs=2, default=(544, 960), metavar=("H", "W"))
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--force", action="store_true",
                        help="replace a prepared set of another input or config at --out")
    args = parser.parse_args(argv)
    root, version = args.root, args.version
    if root is None:
        from vlga.data.synth.cache import DEMO_VERSION, demo_root

        root, version = str(demo_root()), DEMO_VERSION
    config = SampleConfig(image_hw=tuple(args.image_size), num_sweeps=args.num_sweeps)
    report = prepare(root, version, args.out, args.workers, config, progress=not args.no_progress,
                     force=args.force)
    print(
        f"prepared {report.manifest['counts']['samples']} samples ({report.reused} reused) "
        f"in {report.seconds:.1f} s -> {args.out}"
    )
    return 0
