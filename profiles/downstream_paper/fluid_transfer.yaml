# Paper profile: 160 expert demos of fluid_transfer (the count in the paper's results table).
# touchwild sim record --params profiles/downstream_paper/fluid_transfer.yaml --out data/raw/downstream_paper/fluid_transfer
# One demo per session (each with its own QR lead-in and clocks), so sessions record in parallel.
sim:
  source: mujoco
  tasks: [fluid_transfer]
  environments: [lab]
  sessions_per_combination: 160
  demos_per_session: 1
  demo_duration_s: 15.5
  pad_reset_every: 0
  seed: 0
  workers: 16
