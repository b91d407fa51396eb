# Every table of the paper on a 2-core CPU, sized for about 3 hours (docs/evaluation.md):
#   touchwild params show --params profiles/cpu_ablation.yaml > params.new && mv params.new params.yaml && dvc repro
# Planned from rates measured on the 2-core dev machine (touchwild bench policy / bench pretrain /
# bench sim): the same small encoder as the default (96 px, ViT width 96, 2 layers; every encoder
# row the same), ~10 downstream demos per task, 15 policy epochs on every 6th window, 20 episodes per
# evaluation (a Wilson half-width of ~0.2, enough to separate 0.25 from 0.85), and this project's
# `tokens` rows (added below to the default's runs). The estimate was
# ~12 min recording, ~5 min sync and dataset, ~15 min pretraining, ~60 min policies, ~20 min
# evaluation; its fluid row, run on 2026-12-22 (docs/evaluation.md), took 23 min recording, 1 min
# sync and dataset, 4.5 min pretrain@full and 8.5-9.4 min per policy + evaluation, ~3.5 hours for
# the 24 pairs on that machine. Run whole at a42d127 (docs/evaluation.md) on a machine ~2x as fast
# (5.6 policy steps/s): 119 min from an empty clone, every Whole Task 0/20.
# Its test-tube row, run in part (profiles/cpu_ablation_test_tube.yaml): 750 policy steps leave the
# loss at 0.17 and the policies at 0/20; one demo needs ~3300 steps to be learnt
# (profiles/overfit_test_tube.yaml), which 20 policies cannot have in 3 hours on 2 cores. Frozen
# encoders (profiles/cpu_ablation_test_tube_frozen.yaml: 4x the demos, 3030 steps) reach Grasp 2/20
# with pretraining and 0/20 elsewhere: no ordering the intervals separate. Those runs used the stage-1
# defaults of before 2026-12-17's change (2 demos a session, 4 epochs on every 2nd pair, no tactile
# shift or hidden pads); this profile now inherits the new ones (docs/models.md "Choices").
# Its measured figures above predate 70d8129 (stage-1 batch 32 not 64, 15 % of the samples hidden,
# `tokens` read out at its first tokens), which it inherits too: a rerun retrains every stage.
extends: ../params.yaml
sim_downstream:
  sessions_per_combination: 2
  demos_per_session: 5  # 10 demos per task in the lab
policy:
  train: {epochs: 15, lr: 1.0e-3, encoder_lr: 3.0e-4, betas: [0.95, 0.999], weight_decay: 1.0e-6, warmup_steps: 50,
          ema_power: 0.75, ema_max: 0.999, grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 200,
          keep_checkpoints: 2, keep_epochs: [5], val_every_steps: 200, log_every_steps: 10}
  anchor_every: 6  # one window per control step
  split: {val_fraction: 0.1, seed: 42}
  runs:  # added to params.yaml's runs
    test_tube_collection-tokens: {task: test_tube_collection, encoder: tokens, pretrain: tokens}
    pencil_insertion-tokens: {task: pencil_insertion, encoder: tokens, pretrain: tokens}
    fluid_transfer-tokens: {task: fluid_transfer, encoder: tokens, pretrain: tokens}
    whiteboard_erasing-tokens: {task: whiteboard_erasing, encoder: tokens, pretrain: tokens}
evaluate:
  episodes: 20
  runs:  # added to params.yaml's runs; the early-epoch evaluations at epoch 5 of 15
    test_tube_collection-tokens: {policy: test_tube_collection-tokens}
    pencil_insertion-tokens: {policy: pencil_insertion-tokens}
    fluid_transfer-tokens: {policy: fluid_transfer-tokens}
    whiteboard_erasing-tokens: {policy: whiteboard_erasing-tokens}
    test_tube_collection-with_pretraining-early: {weights: epoch_5}
    test_tube_collection-without_pretraining-early: {weights: epoch_5}
