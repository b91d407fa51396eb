"""Child process of the kill -9 test: `python _pretrain_child.py OUT_DIR` trains the tiny config and
prints "step N" after each step, so the parent can kill it mid-run."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from _pretrain_fixtures import SyntheticPairs, tiny_model, tiny_training

from touchwild.models.pretrain import ShuffledBatches, train_mae


class PrintSteps:
    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        if "loss" in metrics:
            print(f"step {step}", flush=True)
            time.sleep(0.1)  # leaves the parent time to kill mid-run


if __name__ == "__main__":
    batches = ShuffledBatches(SyntheticPairs(48), batch_size=8, seed=3)
    train_mae(tiny_model(), tiny_training(), batches, Path(sys.argv[1]), logger=PrintSteps())
