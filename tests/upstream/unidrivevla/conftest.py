"""UniDriveVLA's golden vectors and vlga's tiny UniDriveVLA converted from them (session fixtures)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from udv_golden import GOLDEN, MODEL, Golden, deepspeed_file, qwen_dir

from vlga.convert.unidrivevla import convert


@pytest.fixture(scope="session")
def golden() -> Golden:
    return Golden(GOLDEN)


@pytest.fixture(scope="session")
def converted(golden, tmp_path_factory) -> tuple[Path, dict]:
    """(converter output directory, the model config pointing at it)."""
    tmp = tmp_path_factory.mktemp("unidrivevla")
    model_config = yaml.safe_load(MODEL.read_text())
    ckpt = deepspeed_file(tmp / "mp_rank_00_model_states.pt", golden.section("weights"))
    out = tmp / "converted"
    lora = json.loads(golden.meta["sizes"])["lora"]
    convert(ckpt, out, qwen_dir(tmp / "qwen", model_config), MODEL, lora_alpha=lora["lora_alpha"])
    experts = model_config["experts"]
    experts["understanding"]["config"]["checkpoint"] = str(out / "understanding")
    experts["perception"]["config"]["checkpoint"] = str(out / "perception.safetensors")
    experts["action"]["config"]["checkpoint"] = str(out / "action.safetensors")
    return out, model_config
