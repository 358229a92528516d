"""A callback the kill tests put into a real `vlga fit` process: once the step-level checkpoint of step
``at`` is written it writes ``marker`` and waits there (until SIGTERM, if one comes), so the test signals
the run at a known point."""

import time
from pathlib import Path

from lightning.pytorch.callbacks import Callback


class PauseBeforeStep(Callback):
    def __init__(self, at: int, marker: str):
        self.at, self.marker = at, Path(marker)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if trainer.global_step == self.at:
            self.marker.write_text(str(trainer.global_step))
            deadline = time.monotonic() + 600
            while not trainer.received_sigterm and time.monotonic() < deadline:
                time.sleep(0.05)
