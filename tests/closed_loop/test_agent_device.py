"""The agent's device: the planner is placed on the configured device at setup, and a device this machine
lacks (or no device at all) is refused in one line before any model is loaded or route driven."""

from pathlib import Path

import pytest
import torch

from vlga.checkpoints import export_safetensors
from vlga.cli import main
from vlga.closed_loop import VLGAAgent
from vlga.config import ConfigError
from vlga.policy import VLGAPolicy, load_policy_config

TINY = Path(__file__).parents[2] / "configs/model/tiny.yaml"


@pytest.fixture(scope="module")
def tiny_export(tmp_path_factory):
    path = tmp_path_factory.mktemp("tiny_export") / "tiny.safetensors"
    export_safetensors(VLGAPolicy(load_policy_config(str(TINY))), path)
    return path


def _config(folder, checkpoint, *lines):
    path = folder / "agent.yaml"
    path.write_text("\n".join([f"checkpoint: {checkpoint}", f"planner_config: {TINY}", "rig: synth",
                               "image_size: [96, 192]", *lines]) + "\n")
    return path


def test_setup_puts_the_planner_on_the_configured_device(tmp_path, tiny_export):
    # meta is a device other than the CPU that every machine has: placement is checked, nothing is computed.
    agent = VLGAAgent("localhost", 2000)
    agent.setup(str(_config(tmp_path, tiny_export, "device: meta")))
    policy = agent.planner.policy
    tensors = [*policy.parameters(), *policy.buffers()]
    assert tensors and {t.device for t in tensors} == {torch.device("meta")}
    assert agent.device == torch.device("meta")


@pytest.mark.parametrize("line, visible, message", [
    (None, 0, r"agent\.yaml\.device \(the default\): 'cuda' is not on this machine \(0 cuda devices visible\)"),
    ("device: cuda:7", 2, r"agent\.yaml\.device: 'cuda:7' is not on this machine \(2 cuda devices visible\)"),
    ("device: gpu", 2, r"agent\.yaml\.device: 'gpu' is not a torch device \(e\.g\. cuda, cuda:0, cpu\)$"),
])
def test_a_device_this_machine_lacks_is_refused_at_setup(tmp_path, monkeypatch, line, visible, message):
    monkeypatch.setattr(torch.cuda, "device_count", lambda: visible)

    def no_model(*args, **kwargs):
        raise AssertionError("the model was loaded before the device was checked")

    monkeypatch.setattr("vlga.closed_loop.agent.load_planner", no_model)
    conf = _config(tmp_path, "m.safetensors", *([line] if line else []))
    with pytest.raises(ConfigError, match=message) as refused:
        VLGAAgent("localhost", 2000).setup(str(conf))
    assert "\n" not in str(refused.value)


def test_vlga_drive_refuses_the_default_cuda_once_before_any_route(tmp_path, monkeypatch, capsys, tiny_export):
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 0)  # a CPU-only machine, whatever runs the test
    conf = _config(tmp_path, tiny_export, "jpeg_quality: 90", "dtype: float32")
    out = tmp_path / "run"
    assert main(["drive", "--agent", str(conf), "--routes", "3", "--keyframes", "3", "--max-ticks", "2",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (f"error: {conf}.device (the default): 'cuda' is not on this machine (0 cuda devices visible); "
                   "name a visible one, or cpu\n")
    assert not out.exists()
