# The paper's sizes for a GPU machine (appendix, "Training Hyperparameters for Pretraining"):
# `touchwild params check --params profiles/paper.yaml`; run a stage with `--params profiles/paper.yaml`,
# or copy the merged sections into params.yaml for `dvc repro` (DVC tracks params.yaml only).
extends: ../params.yaml
dataset:
  image_size_px: 224
pretrain:
  model:
    encoder:
      vision: {model_name: ViT-B-16, pretrained: openai, dims: null, image_size_px: 224, quick_gelu: true}
      embed_dim: 768
      fusion: cls
      heads: 8
      dropout: 0.2
    decoder_hidden: 768
    hidden_share: 0.0  # the paper's masking: every sample shows some patches
  train: {epochs: 5, lr: 1.0e-4, clip_lr: 3.0e-5, weight_decay: 2.0e-3, warmup_ratio: 0.1, ema_decay: 0.9995,
          grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 500, keep_checkpoints: 2, val_every_steps: 500,
          log_every_steps: 50, tactile_shift_taxels: 0}
  frame_stride: 2
  batch_size: 128
  loader_workers: 8
  device: auto
policy:  # the appendix's "Detailed Hyperparameters for Downstream Task Training" (docs/policy.md)
  model:
    tactile_dim: 512
    obs_horizon: 2
    action_horizon: 16
    unet: {down_dims: [256, 512, 1024], kernel_size: 5, groups: 8, step_embed_dim: 128}
    diffusion: {train_steps: 50, inference_steps: 16, beta_schedule: squaredcos_cap_v2, prediction_type: epsilon,
                clip_sample: true}
  train: {epochs: 60, lr: 3.0e-4, encoder_lr: 3.0e-5, betas: [0.95, 0.999], weight_decay: 1.0e-6, warmup_steps: 500,
          ema_power: 0.75, ema_max: 0.9999, grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 2000,
          keep_checkpoints: 2, keep_epochs: [10, 20, 30, 40, 50], val_every_steps: 2000, log_every_steps: 50}
  batch_size: 64
  loader_workers: 8
  anchor_every: 1
  split: {val_fraction: 0.05, seed: 42}
  runs:  # added to params.yaml's runs
    test_tube_collection-tokens: {task: test_tube_collection, encoder: tokens, pretrain: tokens}
    pencil_insertion-tokens: {task: pencil_insertion, encoder: tokens, pretrain: tokens}
    fluid_transfer-tokens: {task: fluid_transfer, encoder: tokens, pretrain: tokens}
    whiteboard_erasing-tokens: {task: whiteboard_erasing, encoder: tokens, pretrain: tokens}
# The downstream demos at the paper's counts (197/170/160/105) are recorded per task with
# profiles/downstream_paper/<task>.yaml (docs/sim_tasks.md), into data/raw/.
evaluate:  # the paper: 20 trials per policy
  episodes: 20
  workers: 0
  runs:  # added to params.yaml's runs; the low-epoch evaluations at kept epochs 10 and 30 of 60
    test_tube_collection-tokens: {policy: test_tube_collection-tokens}
    pencil_insertion-tokens: {policy: pencil_insertion-tokens}
    fluid_transfer-tokens: {policy: fluid_transfer-tokens}
    whiteboard_erasing-tokens: {policy: whiteboard_erasing-tokens}
    test_tube_collection-with_pretraining-early: {weights: epoch_10}
    test_tube_collection-without_pretraining-early: {weights: epoch_10}
    test_tube_collection-with_pretraining-epoch_30: {policy: test_tube_collection-with_pretraining, weights: epoch_30}
    test_tube_collection-without_pretraining-epoch_30: {policy: test_tube_collection-without_pretraining, weights: epoch_30}
