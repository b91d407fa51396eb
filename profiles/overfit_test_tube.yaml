# A diagnostic, not a table: can the chain's policy learn one demo and act it out? (docs/evaluation.md
# "What the CPU runs show"). One test-tube demo, the vision-only encoder, every window, 100 epochs
# (3300 steps, ~20 min on 2 free cores):
#   touchwild params show --params profiles/overfit_test_tube.yaml > params.new && mv params.new params.yaml
#   dvc repro policy@test_tube_collection-overfit evaluate@test_tube_collection-overfit
# Measured (2026-12-17): loss 1.1 -> 0.011; open-loop error on its demo 4-8 % of each action range;
# on its own scene it grasps in 5 of 8 DDIM noise seeds and drops the tube before Reorient every
# time; on the 5 unseen scenes of its evaluation 0 of 5 (one demo does not generalise).
extends: cpu_ablation_test_tube.yaml
policy:
  train: {epochs: 100, lr: 1.0e-3, encoder_lr: 3.0e-4, betas: [0.95, 0.999], weight_decay: 1.0e-6, warmup_steps: 50,
          ema_power: 0.75, ema_max: 0.999, grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 1000,
          keep_checkpoints: 2, keep_epochs: [25, 50], val_every_steps: 1000, log_every_steps: 50}
  anchor_every: 1
  runs:
    test_tube_collection-overfit: {task: test_tube_collection, encoder: vision_only, pretrain: full, demos: 1}
evaluate:
  episodes: 5
  runs:
    test_tube_collection-overfit: {policy: test_tube_collection-overfit}
    test_tube_collection-with_pretraining-early: {weights: epoch_25}  # the kept epochs of this profile
    test_tube_collection-without_pretraining-early: {weights: epoch_25}
