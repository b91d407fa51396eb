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
  train: {epochs: 5, lr: 1.0e-4, clip_lr: 3.0e-5, weight_decay: 2.0e-3, warmup_ratio: 0.1, ema_decay: 0.9995,
          grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 500, keep_checkpoints: 2, val_every_steps: 500,
          log_every_steps: 50}
  batch_size: 128
  loader_workers: 8
  device: auto
