# Paper profile: 105 expert demos of whiteboard_erasing (the count in the paper's results table).
# touchwild sim record --params profiles/downstream_paper/whiteboard_erasing.yaml --out data/raw/downstream_paper/whiteboard_erasing
# One demo per session (each with its own QR lead-in and clocks), so sessions record in parallel.
sim:
  source: mujoco
  tasks: [whiteboard_erasing]
  environments: [lab]
  sessions_per_combination: 105
  demos_per_session: 1
  demo_duration_s: 14.5
  pad_reset_every: 0
  seed: 0
  workers: 16
