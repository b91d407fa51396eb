# Paper profile: 197 expert demos of test_tube_collection (the count in the paper's results table).
# touchwild sim record --params profiles/downstream_paper/test_tube_collection.yaml --out data/raw/downstream_paper/test_tube_collection
# One demo per session (each with its own QR lead-in and clocks), so sessions record in parallel.
sim:
  source: mujoco
  tasks: [test_tube_collection]
  environments: [lab]
  sessions_per_combination: 197
  demos_per_session: 1
  demo_duration_s: 17.5
  pad_reset_every: 0
  seed: 0
  workers: 16
