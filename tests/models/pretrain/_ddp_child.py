"""Child of the DDP test, run by torchrun on CPU (gloo): `_ddp_child.py OUT_DIR [STOP_AT_STEP]`."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

import torch.distributed as dist
from _pretrain_fixtures import SyntheticPairs, tiny_model, tiny_training

from touchwild.models.pretrain import ShuffledBatches, train_mae

if __name__ == "__main__":
    dist.init_process_group("gloo")
    rank, world = dist.get_rank(), dist.get_world_size()
    batches = ShuffledBatches(SyntheticPairs(48), batch_size=8, seed=3, rank=rank, world_size=world)
    stop = int(sys.argv[2]) if len(sys.argv) > 2 else None
    result = train_mae(tiny_model(), tiny_training(), batches, Path(sys.argv[1]), stop_at_step=stop)
    print(f"rank {rank} step {result.step} of {result.total_steps} weights {result.ema_weights}", flush=True)
    dist.destroy_process_group()
