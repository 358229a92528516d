"""Prepared-sample files: safetensors written atomically, read back with checksum verification."""

from __future__ import annotations

import hashlib
import json
import struct
from pathlib import Path

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load as st_load
from safetensors.numpy import save as st_save

from vlga.atomic import atomic_write_bytes
from vlga.data.errors import DataError, DataFileNotFoundError
from vlga.data.sample import PreparedSample

_META_KEY = "vlga"


def encode_sample(sample: PreparedSample) -> bytes:
    """PreparedSample -> safetensors bytes; the strings travel as one sorted-JSON metadata entry.

    One entry because safetensors writes a metadata map in arbitrary key order: a single key keeps the
    bytes, and so the checksums, reproducible.
    """
    arrays = {k: np.asarray(v, order="C") for k, v in sample.arrays.items()}
    return st_save(arrays, metadata={_META_KEY: json.dumps(sample.meta, sort_keys=True)})


def write_sample(path: Path, sample: PreparedSample) -> str:
    """Write one sample atomically -> sha256 hex of the file bytes."""
    data = encode_sample(sample)
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def read_sample(path: Path, sha256: str | None = None) -> PreparedSample:
    """Load a prepared file; with ``sha256`` given, a mismatch raises DataError naming the file."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DataFileNotFoundError(f"{path}: prepared sample file not found") from None
    if sha256 is not None and hashlib.sha256(data).hexdigest() != sha256:
        raise DataError(f"{path}: sha256 checksum mismatch (file corrupt or modified; re-run vlga prepare)")
    return decode_sample(data, path)


def decode_sample(data: bytes, path: Path) -> PreparedSample:
    """safetensors bytes -> PreparedSample; malformed bytes raise DataError naming ``path``."""
    try:
        (header_len,) = struct.unpack("<Q", data[:8])
        header = json.loads(data[8 : 8 + header_len])
        arrays = st_load(data)
        meta = json.loads(header.get("__metadata__", {}).get(_META_KEY, "{}"))
    except (SafetensorError, struct.error, ValueError, AttributeError) as exc:
        raise DataError(f"{path}: not a readable safetensors file ({type(exc).__name__})") from None
    return PreparedSample(arrays, meta)


def file_sha256(path: Path) -> str:
    """sha256 hex of a file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()
