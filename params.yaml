sim: &sim  # simulated raw sessions (touchwild stage sim-record): the pretraining corpus; see docs/sim_sessions.md
  source: mujoco  # the MuJoCo gripper world (docs/sim_world.md); or procedural (OpenCV-drawn, faster)
  tasks: [lift_box, lift_bottle, lift_ball, lift_foam_block, stack_blocks, pick_from_clutter, squeeze_sponge,
          wipe_table, push_block, peg_insert, open_lid, hand_over,
          test_tube_collection, pencil_insertion, fluid_transfer, whiteboard_erasing]  # touchwild.sim.world.TASKS
  environments: [kitchen, office, lab, workshop, garden, market, street_night]  # street_night: pretrain OOD
  sessions: 18  # every task and environment at least once (docs/sim_sessions.md)
  demos_per_session: 4  # 72 demos: enough that the stage-1 test split is not one or two demos (docs/models.md)
  demo_duration_s: 4.5  # the task, after the QR lead-in and settle (~2.5 s more video)
  display_refresh_hz: [60.0, 144.0]  # cycled over sessions
  pad_reset_every: 4  # every 4th session has one pad reset
  gripper: tw-sim
  session_prefix: sim  # session ids sim-<task>-<environment>-<n>
  seed: 0
  workers: 2
  clocks:
    camera: {fps: 59.94, drift_ppm_range: [-50.0, 50.0], exposure_ms_range: [4.0, 12.0]}
    display: {page: timer, timer_hz: 30.0, timer_late_ms: 0.5, latency_ms: 8.0, drift_ppm_range: [-100.0, 100.0]}  # page: timer (the release's) or vsync (capture/qr_clock.html)
    pad:
      rate_hz: 23.0
      drift_ppm_range: [-100.0, 100.0]
      device_offset_s_range: [5.0, 600.0]
      loop_jitter_us: 150.0
      usb_latency_ms: 2.0
      usb_jitter_ms: 1.0
      spike_probability: 0.01
      spike_ms_range: [5.0, 50.0]
      drop_probability: 0.005
      reboot_s: 1.5
  lead_in: {hold_s_range: [1.0, 1.8], remove_s: 0.35}
  preroll_s: 1.0
  gap_s_range: [2.0, 4.0]
  postroll_s: 1.0
  adc_noise_counts: 1.5

sim_downstream:  # the downstream tasks' demos for stage 2 (touchwild stage sim-record-downstream); see docs/policy.md
  <<: *sim  # the clocks, lead-in and noise of `sim`; these keys differ
  tasks: [test_tube_collection, pencil_insertion, fluid_transfer, whiteboard_erasing]
  environments: [lab]
  sessions: null
  sessions_per_combination: 1
  demos_per_session: 3  # smoke size; profiles/downstream_paper/ holds the paper's 197/170/160/105
  demo_duration_s: 17.5  # the longest expert (test tube), after the lead-in; shorter ones hold at the end
  pad_reset_every: 0
  session_prefix: simdown
  seed: 1

qr_decode:  # touchwild stage qr-decode; see docs/sync.md
  scan:
    decode_width_px: 640  # frames are downscaled to this width before pyzbar
    stop_after_missing_frames: 30  # the lead-in has ended after this many frames without a code
    max_lead_in_s: 30.0  # no code in this much video: quarantined as "no QR clock code"
    opencv_fallback: true  # cv2.QRCodeDetector where pyzbar finds nothing
    roi_margin: 0.5  # after a read, search a window around the code first (this share of its size on each side)
    roi_code_px: 100  # the window is shrunk so the code spans at most this many px
    full_frame_window: 3  # whole-frame search from the 2nd missed frame on; after this many misses ...
    full_frame_every: 4  # ... only on every 4th frame (the screen is leaving)
    fallback_window_frames: 3  # OpenCV detector: before the first code and within this many frames of the last
  clock:
    code_period_ms: 33.333  # the QR page's timer period
    trim_fraction: 0.03  # tightest bounds ignored on each side (misreads)
    drift_prior_ppm: 50.0  # camera drift prior (a 1-2 s lead-in cannot measure ppm)
    consistency_tol_ms: 0.3  # feasible interval narrower than -tol: flagged inconsistent
    min_codes: 2
    switch_fit: true  # constant refresh wait (60 Hz): fit the switch times seen in blended frames (docs/sync.md)
    switch_min_events: 4  # fewer: the exposure comes from its prior alone
    switch_noise_ms: 0.5  # scatter of one switch time (timer lateness)
    switch_huber_ms: 1.0
    switch_outlier_ms: 4.0  # dropped: a code lit one refresh late (the timer fired after the refresh)
    switch_max_rms_ms: 1.0  # more scatter: the wait varies per code, no switch fit
    switch_max_from_interval_ms: 1.0  # a switch fit outside the interval bounds by more is rejected
  lattice:  # the display's refresh lattice, identified from blended frames (docs/sync.md)
    refresh_hz_candidates: [60.0, 75.0, 90.0, 120.0, 144.0, 165.0, 240.0]
    phase_step_ms: 0.1
    min_share: 0.05  # a neighbour code's share above this makes a frame a blend
    min_blends: 4
    max_blend_rms_ms: 0.5
    min_margin_ms: 1.0  # the best candidate must beat every other offset by this total violation
    distinct_offset_ms: 1.0
  limits:  # a clock fit beyond any of these is quarantined, with the reason (docs/sync.md)
    max_uncertainty_ms: 20.0  # a consistent fit spans at most ~one code period (±15.5 ms at 29.97 fps)
    max_crossing_ms: 17.0  # the codes' bounds may cross by up to one 60 Hz refresh (its lit-time quantisation)
    max_rate_error_ppm: 10000.0  # codes vs the container's times; a camera clock is within 100 ppm, a lead-in measures ±2000
  use_lattice: true
  frame_time_tolerance_ms: 2.0  # container times must equal frame_index / fps within this
  workers: 0  # processes, one per demo; 0 = every core

align:  # touchwild stage align; see docs/sync.md
  pad_clock:
    min_latency_ms: 2.0  # fixed USB + transfer delay of one pad frame (not observable; measure per rig)
    spike_ms: 5.0  # arrival this far above the envelope counts as a spike
    glitch_ms: 20.0  # a frame this far below the robust line (corrupt device time) is left out of the fit
  pairing:
    rate: video  # video: one pair per video frame; tactile: one per left-pad frame
    gap_pad_periods: 1.0  # nearest pad frame farther than this: tactile_gap
  workers: 0

dataset:  # touchwild stage dataset; see docs/dataset.md
  image_size_px: 96  # smoke size for 2 CPU cores; the paper profile: 224
  crop_fraction: 1.0  # square centre crop, share of the shorter side
  jpeg_quality: 90
  row_group_rows: 256  # samples per Parquet row group: the unit stage-1 training shuffles
  skip_lead_in: true  # leave out the QR lead-in frames (counted per episode in rows_in_lead_in)
  lead_in_margin_s: 0.5  # and this long after the last frame showing a code (the screen leaving the view)
  calibration:
    scale_counts: 600.0  # counts above baseline that read 1.0 (saturation); one fixed scale per sensor
    deadband_counts: 15.0
    quiet_share: 0.2  # share of a session's quietest pad frames taken as contact-free (baseline)
    sensor_scale_counts: {}  # per-sensor overrides by id; <raw root>/calibration/<id>.json wins over both
  contact_sheet_frames: 8
  workers: 0  # processes, one per demo; 0 = every core

checks:  # Dagster asset checks on the dataset stage's outputs (pipeline/dataset_checks.py); see docs/dagster.md
  sync:  # per demo; a failure names the session, the demo and the value
    min_qr_codes: 10  # a 1-2 s lead-in at 30 Hz shows 30-60 codes
    qr_residual_p99_ms_max: 5.0  # frame-time target of the 144 Hz case
    qr_uncertainty_ms_max: 10.0  # a 60 Hz display gives ~7 ms; more means a lead-in to re-record
    tactile_gap_share_max: 0.25  # share of samples near a missing pad frame (a pad reset shows here)
  quarantine_share_max: 0.2  # quarantined demos / all demos

pretrain:  # touchwild stage pretrain, one DVC stage per variant (pretrain@<variant>); see docs/models.md
  model:  # smoke size for 2 CPU cores; profiles/paper.yaml: open_clip ViT-B-16 (openai), d = 768
    encoder:
      vision: {model_name: null, pretrained: null, dims: {width: 96, layers: 2, heads: 4, patch_size_px: 16},
               image_size_px: 96, quick_gelu: false}
      embed_dim: 96
      fusion: cls  # the paper's form; `tokens` is this project's variant (variants below)
      heads: 8
      dropout: 0.2
    decoder_hidden: 768  # the paper's, as in profiles/paper.yaml (192 left the decoder short: docs/models.md "Choices")
    mask_ratio_range: [0.6, 0.8]  # per sample
    unmasked_share: 0.05
    hidden_share: 0.15  # not the paper's: 15 % of the samples show no tactile patch (docs/models.md "Choices")
  # smoke: about a thousand steps, so a higher lr (the tower is random, not CLIP) and a faster EMA than the
  # paper's 1e-4 / 3e-5 / 0.9995 (after 300 steps an EMA at 0.9995 is still 86 % the random init)
  train: {epochs: 6, lr: 1.0e-3, clip_lr: 1.0e-3, weight_decay: 2.0e-3, warmup_ratio: 0.05, ema_decay: 0.99,
          grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 100, keep_checkpoints: 2, val_every_steps: 400,
          log_every_steps: 10, tactile_shift_taxels: 6}  # the shift is not the paper's (docs/models.md "Choices")
  batch_size: 32  # steps, not samples, bound the smoke run: 64 reached 0.96x the visible-kept baseline, 32 0.63x (docs/models.md)
  # 0: decode in the training process. On 2 cores a worker's decoding stalls the model's two threads
  # (the bench's loop comparison: 0.86-0.88x of synthetic tensors with one worker, 0.91-0.93x with none); paper: 8
  loader_workers: 0
  frame_stride: 4  # every 4th pair of each demo (60 fps frames are near duplicates; more demos instead)
  device: auto
  tasks: []  # only these tasks; empty: every task of the dataset
  ood_environments: [street_night]  # never trained on; scored and drawn apart
  split: {val_fraction: 0.1, test_fraction: 0.15, seed: 42}  # whole demos; the test split is every variant's
  figure_samples: 6  # rows of each reconstruction figure
  variants:  # the paper's pretraining ablations, and this project's token fusion
    full: {}
    tokens: {fusion: tokens}  # its policies (`<task>-tokens`) are in the profiles only: not in the 40-min default
    without_test_tube_collection: {exclude_tasks: [test_tube_collection]}
    without_whiteboard_erasing: {exclude_tasks: [whiteboard_erasing]}
    demos_25: {demo_fraction: 0.25}  # test MSE against the amount of pretraining data
    demos_50: {demo_fraction: 0.5}

policy:  # touchwild stage policy, one DVC stage per run (policy@<run>); see docs/policy.md
  model:  # smoke size for 2 CPU cores (the encoder is pretrain's); profiles/paper.yaml: U-Net 256/512/1024
    tactile_dim: 512  # without_cross_attention's tactile CNN feature
    obs_horizon: 2
    action_horizon: 16
    action_norm: per_dim  # the actions' ranges: per dimension over the chunk, or per_step (each chunk step its own)
    unet: {down_dims: [32, 64, 128], kernel_size: 5, groups: 8, step_embed_dim: 32}
    diffusion: {train_steps: 50, inference_steps: 16, beta_schedule: squaredcos_cap_v2, prediction_type: epsilon,
                clip_sample: true}
  # smoke: a few hundred steps, so higher rates and a faster EMA than the paper's 3e-4 / 3e-5 / 0.9999
  train: {epochs: 3, lr: 1.0e-3, encoder_lr: 3.0e-4, betas: [0.95, 0.999], weight_decay: 1.0e-6, warmup_steps: 20,
          ema_power: 0.75, ema_max: 0.999, grad_clip_norm: 1.0, seed: 42, checkpoint_every_steps: 100,
          keep_checkpoints: 2, keep_epochs: [1], val_every_steps: 100, log_every_steps: 10,
          freeze_encoder: false}  # epoch 1: the low-epoch ablation; freeze_encoder: docs/policy.md
  batch_size: 32
  loader_workers: 0  # as pretrain's: test_tube_collection-with_pretraining 20-21 s with none, 22-23 s with one
  device: auto
  control_rate_hz: 10.0  # one observation / action step; = env.control_rate_hz of the closed-loop env
  anchor_every: 6  # every 6th row (60 fps) anchors a window: one per control step (1: every row, as diffusion_policy)
  trailing_still_s: null  # keep windows this far into a demo's trailing stillness (null: all; docs/policy.md "Windows")
  sessions: [simdown-*]  # the downstream recordings (sim_record_downstream), not the pretraining corpus
  split: {val_fraction: 0.34, seed: 42}  # whole demos of the task
  runs:  # <task>-<encoder>: each names its task, encoder and pretrain variant (dvc.yaml reads `pretrain`);
    # the paper's four encoders here, this project's `tokens` rows in profiles/ (they would push the default past 40 min)
    test_tube_collection-vision_only: {task: test_tube_collection, encoder: vision_only, pretrain: full}
    test_tube_collection-without_cross_attention: {task: test_tube_collection, encoder: without_cross_attention, pretrain: full}
    test_tube_collection-without_pretraining: {task: test_tube_collection, encoder: without_pretraining, pretrain: full}
    test_tube_collection-with_pretraining: {task: test_tube_collection, encoder: with_pretraining, pretrain: full}
    pencil_insertion-vision_only: {task: pencil_insertion, encoder: vision_only, pretrain: full}
    pencil_insertion-without_cross_attention: {task: pencil_insertion, encoder: without_cross_attention, pretrain: full}
    pencil_insertion-without_pretraining: {task: pencil_insertion, encoder: without_pretraining, pretrain: full}
    pencil_insertion-with_pretraining: {task: pencil_insertion, encoder: with_pretraining, pretrain: full}
    fluid_transfer-vision_only: {task: fluid_transfer, encoder: vision_only, pretrain: full}
    fluid_transfer-without_cross_attention: {task: fluid_transfer, encoder: without_cross_attention, pretrain: full}
    fluid_transfer-without_pretraining: {task: fluid_transfer, encoder: without_pretraining, pretrain: full}
    fluid_transfer-with_pretraining: {task: fluid_transfer, encoder: with_pretraining, pretrain: full}
    whiteboard_erasing-vision_only: {task: whiteboard_erasing, encoder: vision_only, pretrain: full}
    whiteboard_erasing-without_cross_attention: {task: whiteboard_erasing, encoder: without_cross_attention, pretrain: full}
    whiteboard_erasing-without_pretraining: {task: whiteboard_erasing, encoder: without_pretraining, pretrain: full}
    whiteboard_erasing-with_pretraining: {task: whiteboard_erasing, encoder: with_pretraining, pretrain: full}
    # the paper's ablations (docs/evaluation.md): held-out-task pretraining, fewer demos
    test_tube_collection-heldout: {task: test_tube_collection, encoder: with_pretraining, pretrain: without_test_tube_collection}
    whiteboard_erasing-heldout: {task: whiteboard_erasing, encoder: with_pretraining, pretrain: without_whiteboard_erasing}
    test_tube_collection-with_pretraining-demos_1: {task: test_tube_collection, encoder: with_pretraining, pretrain: full, demos: 1}
    test_tube_collection-without_pretraining-demos_1: {task: test_tube_collection, encoder: without_pretraining, pretrain: full, demos: 1}

evaluate:  # touchwild stage evaluate, one DVC stage per evaluation (evaluate@<name>); see docs/evaluation.md
  episodes: 2  # smoke size per evaluation (one round of the 2 workers); the paper (profiles/paper.yaml): 20
  seed_start: 1000000  # episode i: seed_start + i; checked against every training demo's seed
  execute_steps: 8  # of each predicted chunk of 16
  workers: 0  # processes; 0 = every core
  videos: true  # the first success and the first failure of each evaluation (reports/evaluate/<name>/)
  env:  # the closed-loop env (touchwild.sim.env.EnvConfig); image_size_px and obs_horizon follow the policy
    environment: lab
    control_rate_hz: 10.0  # = policy.control_rate_hz
    action_reference: observed
    # the arm is stiffer than the recording hand (weld 0.03 s): the demos' poses name where the hand
    # went, not how far past a surface it pushed, so only a stiff arm presses as the hand did. The
    # demos' own chunks replayed, 6 a task (docs/sim_tasks.md): test tube 0 -> 6 of 6, whiteboard First
    # Erase 0 -> 5, pencil 5 and fluid 6 of 6 either way
    weld_timeconst_s: 0.01
    # each chunk row commanded this far ahead: the wrist trails its setpoint by ~2x its weld's time
    # constant (pencil replays: 0 of 6 on time with the hand's weld, 5-6 of 6 led)
    action_lead_s: 0.02
  runs:  # <name>: {policy: <policy run>, weights: ema | epoch_<e>, sensor_ids: [left, right]}; its own
    # episodes, seed_start, execute_steps where they differ from the section's (validation seeds)
    test_tube_collection-vision_only: {policy: test_tube_collection-vision_only}
    test_tube_collection-without_cross_attention: {policy: test_tube_collection-without_cross_attention}
    test_tube_collection-without_pretraining: {policy: test_tube_collection-without_pretraining}
    test_tube_collection-with_pretraining: {policy: test_tube_collection-with_pretraining}
    pencil_insertion-vision_only: {policy: pencil_insertion-vision_only}
    pencil_insertion-without_cross_attention: {policy: pencil_insertion-without_cross_attention}
    pencil_insertion-without_pretraining: {policy: pencil_insertion-without_pretraining}
    pencil_insertion-with_pretraining: {policy: pencil_insertion-with_pretraining}
    fluid_transfer-vision_only: {policy: fluid_transfer-vision_only}
    fluid_transfer-without_cross_attention: {policy: fluid_transfer-without_cross_attention}
    fluid_transfer-without_pretraining: {policy: fluid_transfer-without_pretraining}
    fluid_transfer-with_pretraining: {policy: fluid_transfer-with_pretraining}
    whiteboard_erasing-vision_only: {policy: whiteboard_erasing-vision_only}
    whiteboard_erasing-without_cross_attention: {policy: whiteboard_erasing-without_cross_attention}
    whiteboard_erasing-without_pretraining: {policy: whiteboard_erasing-without_pretraining}
    whiteboard_erasing-with_pretraining: {policy: whiteboard_erasing-with_pretraining}
    test_tube_collection-heldout: {policy: test_tube_collection-heldout}
    whiteboard_erasing-heldout: {policy: whiteboard_erasing-heldout}
    test_tube_collection-with_pretraining-demos_1: {policy: test_tube_collection-with_pretraining-demos_1}
    test_tube_collection-without_pretraining-demos_1: {policy: test_tube_collection-without_pretraining-demos_1}
    test_tube_collection-with_pretraining-new_sensors: {policy: test_tube_collection-with_pretraining, sensor_ids: [pad-N001, pad-N002]}
    test_tube_collection-with_pretraining-early: {policy: test_tube_collection-with_pretraining, weights: epoch_1}
    test_tube_collection-without_pretraining-early: {policy: test_tube_collection-without_pretraining, weights: epoch_1}
