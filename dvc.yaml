# The one declaration of the pipeline graph (DESIGN.md "One graph, three doors").
# Each stage runs one `touchwild` command; Dagster builds its assets from this file
# (pipeline/dvc_graph.py). Per-session stages say so in `meta` and keep their outputs
# (`persist: true`) so their own per-session cache decides what to recompute: adding a
# session under data/raw/ re-runs only that session's work. Real sessions placed under
# data/raw/<name>/ join the simulated ones in data/raw/sim/ with no change here.
stages:
  sim_record:
    cmd: touchwild stage sim-record --out data/raw/sim --params params.yaml
    deps:
      - sim
      - formats
    params:
      - sim
    outs:
      - data/raw/sim:
          persist: true

  sim_record_downstream:  # the downstream tasks' demos for stage 2 (params.yaml sim_downstream)
    cmd: touchwild stage sim-record-downstream --out data/raw/sim_downstream --params params.yaml
    deps:
      - sim
      - formats
    params:
      - sim_downstream
    outs:
      - data/raw/sim_downstream:
          persist: true

  qr_decode:
    cmd: >-
      touchwild stage qr-decode --raw data/raw --out out/qr
      --params params.yaml --metrics out/metrics/qr_decode.json --plots out/metrics/qr_decode_demos.csv
    deps:
      - data/raw
      - pipeline/stages/qr_decode.py
      - pipeline/sync
      - formats
    params:
      - qr_decode
    outs:
      - out/qr:
          persist: true
    metrics:
      - out/metrics/qr_decode.json:
          cache: false
    plots:  # one row per demo (the clock fit) and per failed session (its error)
      - out/metrics/qr_decode_demos.csv:
          cache: false
          template: bar_horizontal
          x: codes_read
          y: episode
          title: QR codes read per demo
    meta:
      partitioned_by: session
      sessions_root: data/raw

  align:
    cmd: >-
      touchwild stage align --raw data/raw --qr out/qr --out out/align
      --params params.yaml --metrics out/metrics/align.json --plots out/metrics/align_demos.csv
    deps:
      - data/raw
      - out/qr
      - pipeline/stages/align.py
      - pipeline/sync
      - formats
    params:
      - align
    outs:
      - out/align:
          persist: true
    metrics:
      - out/metrics/align.json:
          cache: false
    plots:  # one row per paired demo and per failed session (its error)
      - out/metrics/align_demos.csv:
          cache: false
          template: bar_horizontal
          x: dt_ms_median
          y: episode
          title: median |dt| between a frame and its pad frames per demo (ms)
    meta:
      partitioned_by: session
      sessions_root: data/raw

  dataset:
    cmd: >-
      touchwild stage dataset --raw data/raw --align out/align --qr out/qr --out out
      --params params.yaml --metrics out/metrics/dataset.json --plots out/metrics/dataset_episodes.csv
    deps:
      - data/raw
      - out/qr
      - out/align
      - pipeline/stages/dataset.py
      - pipeline/dataset
      - formats
    params:
      - dataset
    outs:
      - out/dataset
      - out/dataset_cache:
          persist: true
          cache: false
    metrics:
      - out/metrics/dataset.json:
          cache: false
    plots:
      - out/metrics/dataset_episodes.csv:
          cache: false
          template: bar_horizontal
          x: qr_uncertainty_ms
          y: episode
          title: QR clock fit uncertainty per demo (ms)
    meta:
      partitioned_by: session
      sessions_root: data/raw

  sync_report:
    cmd: >-
      touchwild stage sync-report --raw data/raw --qr out/qr --align out/align --dataset out/dataset
      --out reports/sync --params params.yaml --metrics out/metrics/sync_report.json
    deps:
      - data/raw
      - out/qr
      - out/align
      - out/dataset
      - pipeline/stages/sync_report.py
      - pipeline/sync/figures.py
      - pipeline/dataset/contact_sheet.py
    params:
      - dataset.contact_sheet_frames
    metrics:
      - out/metrics/sync_report.json:
          cache: false
    plots:
      - reports/sync:
          persist: true
    meta:
      partitioned_by: session
      sessions_root: data/raw

  pretrain:  # stage 1, one run per variant of params.yaml pretrain.variants (docs/models.md)
    foreach: ${pretrain.variants}
    do:
      cmd: >-
        touchwild stage pretrain --dataset out/dataset --out out/pretrain/${key} --variant ${key}
        --figures reports/pretrain/${key} --params params.yaml --metrics out/metrics/pretrain/${key}.json
      deps:
        - out/dataset
        - pipeline/stages/pretrain.py
        - pipeline/pretrain
        - pipeline/train_run.py
        - models
        - formats
      params:
        - pretrain.model
        - pretrain.train
        - pretrain.batch_size
        - pretrain.frame_stride
        - pretrain.device
        - pretrain.tasks
        - pretrain.ood_environments
        - pretrain.split
        - pretrain.figure_samples
        - pretrain.variants.${key}
      outs:
        - out/pretrain/${key}:
            persist: true  # its checkpoints: a killed run resumes (pretrain.py keeps them only for the same run)
      metrics:
        - out/metrics/pretrain/${key}.json:
            cache: false
      plots:
        - reports/pretrain/${key}:
            cache: false

  pretrain_report:  # every variant's test scores; test MSE against the number of pretraining demos
    cmd: >-
      touchwild stage pretrain-report --pretrain out/pretrain --reports reports/pretrain
      --out reports/pretrain_summary --params params.yaml --metrics out/metrics/pretrain_report.json
    deps:
      - out/pretrain
      - reports/pretrain
      - pipeline/stages/pretrain_report.py
      - pipeline/pretrain/figures.py
    params:
      - pretrain.variants
    metrics:
      - out/metrics/pretrain_report.json:
          cache: false
    plots:
      - reports/pretrain_summary:
          cache: false

  policy:  # stage 2, one run per entry of params.yaml policy.runs (docs/policy.md)
    foreach: ${policy.runs}
    do:
      cmd: >-
        touchwild stage policy --dataset out/dataset --stage1 out/pretrain/${item.pretrain} --raw data/raw
        --out out/policy/${key} --variant ${key} --params params.yaml
        --metrics out/metrics/policy/${key}.json --plots out/metrics/policy/${key}_loss.csv
      deps:
        - out/dataset
        - out/pretrain/${item.pretrain}
        - data/raw
        - pipeline/stages/policy.py
        - pipeline/policy
        - pipeline/train_run.py
        - pipeline/oracle_state.py
        - models
        - formats
      params:
        - policy.model
        - policy.train
        - policy.batch_size
        - policy.device
        - policy.control_rate_hz
        - policy.anchor_every
        - policy.sessions
        - policy.split
        - policy.runs.${key}
      outs:
        - out/policy/${key}:
            persist: true  # its checkpoints: a killed run resumes (policy.py keeps them only for the same run)
      metrics:
        - out/metrics/policy/${key}.json:
            cache: false
      plots:
        - out/metrics/policy/${key}_loss.csv:
            cache: false
            x: step
            y: loss
            title: training loss (denoising MSE)

  policy_report:  # every policy run's losses; the downstream training-loss figure
    cmd: >-
      touchwild stage policy-report --curves out/metrics/policy --out reports/policy_summary
      --params params.yaml --metrics out/metrics/policy_report.json
    deps:
      - out/metrics/policy
      - pipeline/stages/policy_report.py
    params:
      - policy.runs
    metrics:
      - out/metrics/policy_report.json:
          cache: false
    plots:
      - reports/policy_summary:
          cache: false

  evaluate:  # closed-loop rollouts, one per entry of params.yaml evaluate.runs (docs/evaluation.md)
    foreach: ${evaluate.runs}
    do:
      cmd: >-
        touchwild stage evaluate --policy out/policy/${item.policy} --raw data/raw --out out/evaluate/${key}
        --variant ${key} --figures reports/evaluate/${key} --params params.yaml
        --metrics out/metrics/evaluate/${key}.json
      deps:
        - out/policy/${item.policy}
        - data/raw
        - pipeline/stages/evaluate.py
        - pipeline/evaluate
        - sim
        - models
        - formats
      params:
        - evaluate.episodes
        - evaluate.seed_start
        - evaluate.execute_steps
        - evaluate.videos
        - evaluate.env
        - evaluate.runs.${key}
      outs:
        - out/evaluate/${key}
      metrics:
        - out/metrics/evaluate/${key}.json:
            cache: false
      plots:
        - reports/evaluate/${key}:
            cache: false

  paper_report:  # the paper's tables and figures in simulation, and reports/index.html (docs/evaluation.md)
    cmd: >-
      touchwild stage paper-report --evaluate out/evaluate --policy out/policy --dataset out/dataset
      --sync reports/sync --pretraining reports/pretrain_summary --losses reports/policy_summary
      --videos reports/evaluate --out reports --params params.yaml --metrics out/metrics/paper_report.json
    deps:
      - out/evaluate
      - out/policy
      - out/dataset
      - reports/sync
      - reports/pretrain_summary
      - reports/policy_summary
      - reports/evaluate
      - pipeline/stages/paper_report.py
      - pipeline/stages/sync_report.py  # the front page's sync thresholds
      - pipeline/report
    params:
      - evaluate.episodes
      - evaluate.runs
    outs:
      - reports/paper:
          cache: false
      - reports/index.html:
          cache: false
    metrics:
      - out/metrics/paper_report.json:
          cache: false
