"""Stage-1 training: `train_mae` (the loop), its batch sources, optimiser and resumable checkpoints."""

from touchwild.models.batches import Batch, BatchSource, ShuffledBatches
from touchwild.models.pretrain.train import (
    EMA_WEIGHTS,
    MAE_WEIGHTS,
    TrainResult,
    evaluate,
    train_mae,
)
from touchwild.models.training import MetricsLogger, TrainingDiverged

__all__ = [
    "EMA_WEIGHTS",
    "MAE_WEIGHTS",
    "Batch",
    "BatchSource",
    "MetricsLogger",
    "ShuffledBatches",
    "TrainResult",
    "TrainingDiverged",
    "evaluate",
    "train_mae",
]
