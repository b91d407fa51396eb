sim:  # simulated raw sessions (touchwild sim record); see docs/sim_sessions.md
  source: procedural  # or mujoco
  tasks: [cube_pick, test_tube_collection]
  environments: [lab, kitchen]
  sessions_per_combination: 1
  demos_per_session: 2
  demo_duration_s: 6.0
  display_refresh_hz: [60.0, 144.0]  # cycled over sessions
  pad_reset_every: 4  # every 4th session has one pad reset
  gripper: tw-sim
  seed: 0
  workers: 2
  clocks:
    camera: {fps: 59.94, drift_ppm_range: [-50.0, 50.0], exposure_ms_range: [4.0, 12.0]}
    display: {timer_hz: 30.0, timer_late_ms: 0.5, latency_ms: 8.0, drift_ppm_range: [-100.0, 100.0]}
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

dataset:  # touchwild stage dataset; see docs/dataset.md
  image_size_px: 224
  crop_fraction: 1.0  # square centre crop, share of the shorter side
  jpeg_quality: 90
  row_group_rows: 256  # samples per Parquet row group: the unit stage-1 training shuffles
  calibration:
    scale_counts: 600.0  # counts above baseline that read 1.0 (saturation); one fixed scale per sensor
    deadband_counts: 15.0
    quiet_share: 0.2  # share of a session's quietest pad frames taken as contact-free (baseline)
    sensor_scale_counts: {}  # per-sensor overrides by id; <raw root>/calibration/<id>.json wins over both
  contact_sheet_frames: 8
  workers: 0  # processes, one per demo; 0 = every core
