# Every dvc.yaml stage as an asset; per-session stages partitioned by session (see docs/dagster.md).
type: touchwild.pipeline.dagster_dvc.DvcProjectComponent
attributes:
  project_dir: "."
