"""`vlga prepare` killed with SIGKILL mid-run and run again gives the bytes of a clean run, manifest included."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from vlga.cli import main


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_killed_prepare_rerun_is_byte_identical_to_a_clean_run(tiny_synth, tmp_path):
    args = ["prepare", "--root", str(tiny_synth), "--version", "v1.0-mini", "--image-size", "28", "50",
            "--num-sweeps", "2", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "clean")]) == 0
    out = tmp_path / "killed"
    for written in (2, 6):  # killed twice, at different points, before finishing
        proc = subprocess.Popen([sys.executable, "-m", "vlga.cli", *args, "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 180
            while len(list((out / "samples").glob("*.safetensors"))) < written:
                assert proc.poll() is None and time.monotonic() < deadline, "prepare ended before the kill"
                time.sleep(0.01)
            os.kill(proc.pid, signal.SIGKILL)
            assert proc.wait(timeout=30) == -signal.SIGKILL
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        assert not (out / "manifest.json").exists()
    assert main([*args, "--out", str(out)]) == 0
    clean, resumed = tree(tmp_path / "clean"), tree(out)
    assert resumed.keys() == clean.keys() and "manifest.json" in clean
    assert all(resumed[k] == clean[k] for k in clean)
    assert main([*args, "--out", str(out)]) == 0  # a complete set, run again: nothing changes
    assert tree(out) == clean
