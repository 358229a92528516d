"""The embedded demo dataset, generated once into `$VLGA_CACHE` (default ~/.cache/vlga), keyed by config."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from vlga.data.synth.writer import VERSION, SynthConfig, generate

DEMO_VERSION = VERSION


def cache_dir() -> Path:
    """Root of vlga's caches: ``$VLGA_CACHE`` or ``~/.cache/vlga``."""
    return Path(os.environ.get("VLGA_CACHE") or Path.home() / ".cache" / "vlga")


def demo_root(config: SynthConfig | None = None) -> Path:
    """Path of the demo dataset for ``config``, generating it first if absent.

    Generation happens in a private temporary directory renamed into place at the end, so a crashed or
    concurrent run never leaves a partial dataset under the final name.
    """
    config = config or SynthConfig()
    final = cache_dir() / "datasets" / config.key()
    if final.exists():
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        generate(tmp, config)
        os.rename(tmp, final)
    except OSError:
        if not final.exists():
            raise
        # Another process finished the same dataset first; ours is a redundant private copy.
        shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
