# The test-tube row of the main table on frozen encoders (policy.train.freeze_encoder, docs/policy.md):
# 40 test-tube demos, each encoder kept at its starting weights (stage 1's for with_pretraining, the
# seeded init for the rest: every row alike), each frame encoded once, 15 epochs (3030 steps of the
# denoiser, ~8 min a policy on 2 free cores), 20 episodes. Commands as cpu_ablation_test_tube.yaml's.
# Measured (2026-12-17, docs/evaluation.md "What the CPU runs show"): Grasp 2/20 with_pretraining,
# 0/20 vision_only, without_cross_attention and without_pretraining; every other column 0/20.
extends: cpu_ablation_test_tube.yaml
sim_downstream:
  sessions_per_combination: 8  # 40 test-tube demos in the lab
policy:
  train: {freeze_encoder: true, epochs: 15, keep_epochs: [5], checkpoint_every_steps: 1000, val_every_steps: 1000}
  loader_workers: 0  # the windows are built once: nothing left for a worker to do
