"""What `touchwild ui` and the Dagster metadata point a person at: MLflow's runs view (not its GenAI
onboarding), and a Dagster instance that opens without the community sign-up dialog."""

import pytest

from touchwild.pipeline import stage_outputs, tracking
from touchwild.pipeline.commands.ui import ensure_dagster_home, mlflow_page


@pytest.fixture
def local_mlflow(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    monkeypatch.setenv(stage_outputs.MLFLOW_UI_ENV, "http://127.0.0.1:5123/")
    return tmp_path


def test_ui_address_names_the_runs_view_on_experiment_and_run_pages():
    ui = "http://127.0.0.1:5000/"
    assert (
        tracking.ui_address(ui, "7") == "http://127.0.0.1:5000/#/experiments/7?workflowType=machine_learning"
    )
    assert (
        tracking.ui_address(ui, "7", "abc")
        == "http://127.0.0.1:5000/#/experiments/7/runs/abc?workflowType=machine_learning"
    )


def test_the_printed_page_and_the_run_link_open_the_runs_view(local_mlflow):
    """`touchwild ui` prints the experiment's runs table even before any stage ran (it makes the
    experiment, tagged); the Dagster metadata links the stage's newest run, in the same view."""
    from mlflow import MlflowClient

    assert stage_outputs.mlflow_run_link(local_mlflow, "qr_decode") is None  # no store yet
    page = mlflow_page(local_mlflow, "http://127.0.0.1:5123")
    client = MlflowClient(f"sqlite:///{local_mlflow / 'mlflow.db'}")
    experiment = client.get_experiment_by_name(tracking.EXPERIMENT)
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    assert (
        page
        == f"http://127.0.0.1:5123/#/experiments/{experiment.experiment_id}?workflowType=machine_learning"
    )
    with tracking.stage_run("qr_decode") as run:
        pass
    link = stage_outputs.mlflow_run_link(local_mlflow, "qr_decode")
    assert link == (
        f"http://127.0.0.1:5123/#/experiments/{experiment.experiment_id}/runs/{run.run_id}"
        "?workflowType=machine_learning"
    )
    assert mlflow_page(local_mlflow, "http://127.0.0.1:5123") == page  # made once


def test_the_dagster_home_turns_the_community_dialog_off(tmp_path):
    """Dagster's webserver shows its sign-up dialog while the instance's `nux.enabled` holds (it
    answers the UI's `shouldShowNux` query with it); the home we write turns it off."""
    from dagster import DagsterInstance

    home = ensure_dagster_home(tmp_path / "home", tmp_path)
    with DagsterInstance.from_config(str(home)) as instance:
        assert not instance.nux_enabled
        assert not instance.telemetry_enabled
