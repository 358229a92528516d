"""Smoke tests of the paper-scale benchmarks: the CPU one on the tiny model, the GPU one's refusal on CPU and
its budget (a check without the time left is a FAIL line, never an overrun)."""

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from vlga.policy import VLGAPolicy, load_policy_config

pytestmark = pytest.mark.long

BENCHMARKS = Path(__file__).parents[2] / "benchmarks"


def test_paper_scale_prints_verdicts_and_result_on_the_tiny_model():
    args = ["--models", "tiny", "--image", "64", "96", "--text-tokens", "10"]
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "paper_scale.py"), *args], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert any(line.startswith("SDPA check:") for line in lines)
    verdicts = [line for line in lines if line.startswith("VERDICT tiny")]
    assert len(verdicts) == 4 and all("GB per GPU" in v for v in verdicts[:2]) and "host RAM per rank" in verdicts[2]
    result = dict(field.split("=") for field in lines[-1].removeprefix("RESULT ").split())
    u = VLGAPolicy(load_policy_config(BENCHMARKS.parent / "configs/model/tiny.yaml")).experts["understanding"]
    assert int(result["tiny_u_params"]) == sum(p.numel() for p in u.parameters())


@pytest.mark.skipif(torch.cuda.is_available(), reason="the refusal is for machines without CUDA")
def test_gpu_paper_scale_refuses_in_one_line_without_cuda():
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "gpu_paper_scale.py")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "needs a CUDA GPU" in proc.stderr


def test_gpu_paper_scale_skips_with_a_fail_line_what_the_budget_cannot_hold():
    # A 1 s budget (10 s in a dry run) is below every check's cap: each is skipped, none starts.
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "gpu_paper_scale.py"), "--dry-run", "--budget-s", "1"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    skipped = [line.split(":")[0] for line in lines if line.startswith("FAIL") and ": skipped, " in line]
    assert skipped == ["FAIL agent", "FAIL flex", "FAIL memory_geometry", "FAIL memory_joint", "FAIL plan",
                       "FAIL flex_base"]
    assert not any(line.startswith("PASS") for line in lines)
    assert lines[-1].startswith("RESULT pass=0 fail=6 dry_run=1 ")
