# The `state` oracle of every task (docs/evaluation.md "The oracle"): the same windows, actions,
# horizons, normaliser and U-Net as the learned rows, with the privileged state the task's expert
# reads (the ground truth's oracle_* columns: objects' poses in the camera frame, the decision
# variable) in place of the image and the pads. A diagnostic of the actions, the control interface,
# the lead and the demos, before any perception work. In a clean clone:
#   touchwild params show --params profiles/cpu_oracle.yaml > params.new && mv params.new params.yaml
#   dvc repro evaluate@test_tube_collection-state-val evaluate@test_tube_collection-state-e25-val  # the lever
#   dvc repro evaluate@test_tube_collection-state evaluate@pencil_insertion-state \
#     evaluate@fluid_transfer-state evaluate@whiteboard_erasing-state                             # the cells
# Seeds: demos from sim_downstream.seed 1; the epochs were chosen on validation seeds 2,000,100-119
# (the `-val` evaluations: 25 epochs against 100); the cells are seeds 4,000,000 on, used for nothing
# else. Measured 2026-12-23/24 (docs/evaluation.md "The oracle"), OMP_NUM_THREADS=1 per process, cores
# shared by 2-4 jobs: recording 36 min for the 120 downstream demos; a 25-epoch policy 1800-2025
# steps, a 100-epoch one 7200-8100 steps (3.8 steps/s with one thread and one other job: ~32 min);
# 20 validation episodes 4-10 min.
# Since 2026-12-24's sixth session the recording is the in-hand experts' that miss on purpose and the
# state carries the goal offsets (docs/evaluation.md "Where the rod must go"): `test_tube_collection-state`
# rerun today is the test tube oracle with both levers, 27/50 [0.40, 0.67] on 2,000,100-149
#   dvc repro evaluate@test_tube_collection-state-val50 evaluate@test_tube_collection-state-unused
# (its cell on 9,000,000-049); the rows above were measured with the expert and state of their day.
extends: ../params.yaml
sim_downstream:
  sessions_per_combination: 6
  demos_per_session: 5  # 30 demos per task in the lab
pretrain:
  variants:  # added to params.yaml's: the oracle loads no stage-1 weights, but dvc.yaml hands every
    # policy run a stage-1 folder; this one pretrains on 2 % of the demos (a few minutes), not all
    architecture_only: {demo_fraction: 0.02}
policy:
  model:  # twice the default U-Net's widths (32/64/128): every cell of docs/evaluation.md was measured with it
    unet: {down_dims: [64, 128, 256], kernel_size: 5, groups: 8, step_embed_dim: 64}
  train: {epochs: 100, lr: 1.0e-3, encoder_lr: 3.0e-4, betas: [0.95, 0.999], weight_decay: 1.0e-6, warmup_steps: 100,
          ema_power: 0.75, ema_max: 0.999, grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 500,
          keep_checkpoints: 2, keep_epochs: [], val_every_steps: 500, log_every_steps: 50}
  batch_size: 64
  split: {val_fraction: 0.1, seed: 42}
  runs:  # added to params.yaml's runs
    test_tube_collection-state: {task: test_tube_collection, encoder: state, pretrain: architecture_only}
    pencil_insertion-state: {task: pencil_insertion, encoder: state, pretrain: architecture_only}
    fluid_transfer-state: {task: fluid_transfer, encoder: state, pretrain: architecture_only}
    whiteboard_erasing-state: {task: whiteboard_erasing, encoder: state, pretrain: architecture_only}
    # the lever's baseline, on the validation seeds only: a quarter of the optimisation
    test_tube_collection-state-e25: {task: test_tube_collection, encoder: state, pretrain: architecture_only, epochs: 25}
    pencil_insertion-state-e25: {task: pencil_insertion, encoder: state, pretrain: architecture_only, epochs: 25}
    # the next step of the same lever (2026-12-24): twice the optimisation, on the validation seeds only
    test_tube_collection-state-e200: {task: test_tube_collection, encoder: state, pretrain: architecture_only, epochs: 200}
    test_tube_collection-state-still: {task: test_tube_collection, encoder: state, pretrain: architecture_only,
                                       trailing_still_s: 0.5}  # the stillness lever (docs/evaluation.md)
    test_tube_collection-state-ps: {task: test_tube_collection, encoder: state, pretrain: architecture_only,
                                    model: {action_norm: per_step}}  # the action ranges per chunk step
evaluate:
  episodes: 50
  seed_start: 4000000  # the cells: seeds no setting was chosen on
  workers: 1  # one process an evaluation, so two evaluations run side by side on 2 cores
  runs:  # added to params.yaml's runs
    test_tube_collection-state: {policy: test_tube_collection-state}
    pencil_insertion-state: {policy: pencil_insertion-state}
    fluid_transfer-state: {policy: fluid_transfer-state, episodes: 30}  # 30: the session's time
    whiteboard_erasing-state: {policy: whiteboard_erasing-state, episodes: 30}
    # validation: the seeds the epochs were chosen on
    test_tube_collection-state-val: {policy: test_tube_collection-state, episodes: 20, seed_start: 2000100}
    pencil_insertion-state-val: {policy: pencil_insertion-state, episodes: 20, seed_start: 2000100}
    test_tube_collection-state-e25-val: {policy: test_tube_collection-state-e25, episodes: 20, seed_start: 2000100}
    pencil_insertion-state-e25-val: {policy: pencil_insertion-state-e25, episodes: 20, seed_start: 2000100}
    test_tube_collection-state-e200-val: {policy: test_tube_collection-state-e200, episodes: 20, seed_start: 2000100}
    test_tube_collection-state-still-val: {policy: test_tube_collection-state-still, episodes: 20, seed_start: 2000100}
    # the state held in its training range (docs/evaluation.md "Inputs past their training range"): N 50
    test_tube_collection-state-val50: {policy: test_tube_collection-state, episodes: 50, seed_start: 2000100}
    # both levers' cell (the missing expert, the goal offset): seeds used for nothing else
    test_tube_collection-state-unused: {policy: test_tube_collection-state, episodes: 50, seed_start: 9000000}
    fluid_transfer-state-val50: {policy: fluid_transfer-state, episodes: 50, seed_start: 2000100}
    whiteboard_erasing-state-val50: {policy: whiteboard_erasing-state, episodes: 50, seed_start: 2000100}
    test_tube_collection-state-ps-val: {policy: test_tube_collection-state-ps, episodes: 50, seed_start: 2000100}
    # the inference levers, evaluation only: 4 of 16 steps executed, DDPM 50 (no gain: the cells keep 8, DDIM 16)
    test_tube_collection-state-val-x4: {policy: test_tube_collection-state, episodes: 20, seed_start: 2000100, execute_steps: 4}
    pencil_insertion-state-val-x4: {policy: pencil_insertion-state, episodes: 20, seed_start: 2000100, execute_steps: 4}
    test_tube_collection-state-val-ddpm: {policy: test_tube_collection-state, episodes: 20, seed_start: 2000100, sampler: ddpm, inference_steps: 50}
    pencil_insertion-state-val-ddpm: {policy: pencil_insertion-state, episodes: 20, seed_start: 2000100, sampler: ddpm, inference_steps: 50}
