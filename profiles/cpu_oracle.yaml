# The `state` oracle of every task (docs/evaluation.md "The oracle"): the same windows, actions,
# horizons, normaliser and U-Net as the learned rows, with the privileged state the task's expert
# reads (the ground truth's oracle_* columns: objects' poses in the camera frame, the decision
# variable) in place of the image and the pads. A diagnostic of the actions, the control interface,
# the lead and the demos, before any perception work. In a clean clone:
#   touchwild params show --params profiles/cpu_oracle.yaml > params.new && mv params.new params.yaml
#   dvc repro evaluate@pencil_insertion-state evaluate@fluid_transfer-state \
#     evaluate@test_tube_collection-state evaluate@whiteboard_erasing-state
# Seeds: demos from sim_downstream.seed 1; evaluation from 3,000,000 (never used to choose anything).
# Measured 2026-12-23 (docs/evaluation.md "The oracle"), cores shared, OMP_NUM_THREADS=1 (two torch
# threads beside another job made a step ~10x slower): recording 36 min for the 120 downstream demos,
# a policy 1800-2025 steps at 1.2-2.8 steps/s, an evaluation of 50 episodes 9-15 min; test tube and
# pencil Whole Task 0/50 (Grasp 35/50, Reorient 7/50); fluid and whiteboard not finished.
extends: ../params.yaml
sim_downstream:
  sessions_per_combination: 6
  demos_per_session: 5  # 30 demos per task in the lab
pretrain:
  variants:  # added to params.yaml's: the oracle loads no stage-1 weights, but dvc.yaml hands every
    # policy run a stage-1 folder; this one pretrains on 2 % of the demos (a few minutes), not all
    architecture_only: {demo_fraction: 0.02}
policy:
  train: {epochs: 25, lr: 1.0e-3, encoder_lr: 3.0e-4, betas: [0.95, 0.999], weight_decay: 1.0e-6, warmup_steps: 100,
          ema_power: 0.75, ema_max: 0.999, grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 500,
          keep_checkpoints: 2, keep_epochs: [], val_every_steps: 500, log_every_steps: 50}
  batch_size: 64
  split: {val_fraction: 0.1, seed: 42}
  runs:  # added to params.yaml's runs
    test_tube_collection-state: {task: test_tube_collection, encoder: state, pretrain: architecture_only}
    pencil_insertion-state: {task: pencil_insertion, encoder: state, pretrain: architecture_only}
    fluid_transfer-state: {task: fluid_transfer, encoder: state, pretrain: architecture_only}
    whiteboard_erasing-state: {task: whiteboard_erasing, encoder: state, pretrain: architecture_only}
evaluate:
  episodes: 50
  seed_start: 3000000
  runs:  # added to params.yaml's runs
    test_tube_collection-state: {policy: test_tube_collection-state}
    pencil_insertion-state: {policy: pencil_insertion-state}
    fluid_transfer-state: {policy: fluid_transfer-state}
    whiteboard_erasing-state: {policy: whiteboard_erasing-state}
