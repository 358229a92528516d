import shutil
from pathlib import Path

import pytest

CONFIGS = Path(__file__).parents[2] / "configs"


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A scratch run directory holding a copy of configs/, as a user's checkout would."""
    shutil.copytree(CONFIGS, tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def fast(*extra: str) -> list[str]:
    """Trainer overrides that keep a demo run to seconds."""
    return ["--trainer.max_epochs", "1", "--trainer.limit_train_batches", "3", "--trainer.limit_val_batches", "1",
            "--trainer.enable_progress_bar", "false", "--trainer.enable_model_summary", "false", *extra]
