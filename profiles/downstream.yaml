# The paper's four downstream tasks, small: `touchwild sim record --params profiles/downstream.yaml
#   --out data/raw/downstream` records expert demos (raw format + ground_truth/) through the
# MuJoCo source; the paper's counts are in profiles/downstream_paper/<task>.yaml. See docs/sim_tasks.md.
sim:
  source: mujoco
  tasks: [test_tube_collection, pencil_insertion, fluid_transfer, whiteboard_erasing]
  environments: [lab]
  sessions_per_combination: 1
  demos_per_session: 2
  demo_duration_s: 17.5  # the longest expert (test tube), after the lead-in; shorter ones hold at the end
  display_refresh_hz: [60.0, 144.0]
  pad_reset_every: 0
  seed: 0
  workers: 2

env:  # closed-loop evaluation, touchwild.sim.make(task, seed, config=EnvConfig.from_params(path))
  environment: lab
  control_rate_hz: 10.0  # the policy's action rate
  image_latency_ms: 0.0
  tactile_latency_ms: 0.0
  image_size_px: 224
  jpeg_quality: 90
  scale_counts: 600.0  # = dataset.calibration.scale_counts
  deadband_counts: 15.0
  action_reference: commanded
  weld_timeconst_s: 0.01  # a stiff arm, as params.yaml evaluate.env (the recording hand's is 0.03)
  action_lead_s: 0.02  # step_chunk leads each row by the arm's lag (as params.yaml evaluate.env)
