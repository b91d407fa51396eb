# Paper profile: 170 expert demos of pencil_insertion (the count in the paper's results table).
# touchwild sim record --params profiles/downstream_paper/pencil_insertion.yaml --out data/raw/downstream_paper/pencil_insertion
# One demo per session (each with its own QR lead-in and clocks), so sessions record in parallel.
sim:
  source: mujoco
  tasks: [pencil_insertion]
  environments: [lab]
  sessions_per_combination: 170
  demos_per_session: 1
  demo_duration_s: 11.5
  pad_reset_every: 0
  seed: 0
  workers: 16
