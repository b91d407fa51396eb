"""Child process of the kill -9 test: `python _policy_child.py OUT_DIR` trains the tiny policy and
prints "step N" after each logged step, so the parent can kill it mid-run."""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[2]))  # the tests folder: _tower_fixtures

from _policy_fixtures import SyntheticWindows, tiny_policy, tiny_training

from touchwild.models.batches import ShuffledBatches
from touchwild.models.policy.train import train_policy


class PrintSteps:
    def log_metrics(self, metrics: dict[str, float], step: int) -> None:
        if "loss" in metrics:
            print(f"step {step}", flush=True)
            time.sleep(0.1)  # leaves the parent time to kill mid-run


if __name__ == "__main__":
    windows = SyntheticWindows(48)
    batches = ShuffledBatches(windows, batch_size=8, seed=3)
    train_policy(
        tiny_policy(), tiny_training(), batches, Path(sys.argv[1]), windows.low_dim(), logger=PrintSteps()
    )
