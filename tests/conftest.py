import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
# Under pytest-xdist each worker gets its share of the cores, so workers do not oversubscribe them.
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
torch.set_num_threads(max(1, min(2, (os.cpu_count() or 1) // _WORKERS)))

from plugin_fixture import PLUGIN_FIXTURE  # noqa: E402 - tests/ is on the path from the line above


@pytest.fixture(scope="session")
def installed_plugin(tmp_path_factory):
    """A real `pip install` of the fixture package into a private target directory."""
    target = tmp_path_factory.mktemp("plugin_site")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--no-index", "--target", str(target), str(PLUGIN_FIXTURE)], check=True)
    return target


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A site directory on sys.path for this test, where :func:`write_dist` fakes installed distributions."""
    path = tmp_path / "site"
    path.mkdir()
    monkeypatch.syspath_prepend(str(path))
    return path


@pytest.fixture
def with_plugin(installed_plugin, monkeypatch):
    """The fixture package importable and its entry points registered, for this test only."""
    monkeypatch.syspath_prepend(str(installed_plugin))
    return installed_plugin


def pytest_configure(config):
    """Under pytest-xdist the controller writes the demo set before the workers start: each worker's first test
    that reads it would otherwise generate the whole set at the same time as the other (a minute of both cores
    on a fresh clone). Without xdist the first such test generates it, as for a user."""
    if getattr(config.option, "numprocesses", None) and not hasattr(config, "workerinput"):
        from vlga.data.synth import demo_root

        demo_root()


def pytest_collection_modifyitems(items):
    """Modules marked `long` first (a stable sort keeps every other test in its place): xdist hands modules out
    in collection order, and a long module handed out last would keep one worker busy after the other is done."""
    items.sort(key=lambda item: item.get_closest_marker("long") is None)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)
