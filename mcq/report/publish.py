"""Logging a finished report to MLflow, as a run of its own beside the runs it read.

The run is tagged ``mcq.kind=report`` so that no report is ever read back as one of an
experiment's runs, and it carries each claim's verdict as a tag so that verdicts of
reports made at different commits can be compared in the MLflow UI.
"""

from __future__ import annotations

from pathlib import Path

import mcq
from mcq.report.runs import REPORT_KIND_TAG
from mcq.tracking import experiment_id, git_commit

__all__ = ["log_report"]


def log_report(uri: str, mlflow_experiment: str, report, out: Path) -> str:
    """Log the folder ``out`` (HTML, PNGs, JSON) as artifacts under ``report/``; returns the run id."""
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = experiment_id(client, mlflow_experiment, uri)
    tags = {REPORT_KIND_TAG: "report", "report_of": report.experiment, "mcq.version": mcq.__version__}
    commit = git_commit()
    if commit:
        tags["git_commit"] = commit
    for c in report.claims:
        tags[f"claim.{c.id}"] = c.verdict
    run = client.create_run(exp, run_name=f"report-{report.experiment.replace(' ', '-')}", tags=tags)
    rid = run.info.run_id
    try:
        client.log_metric(rid, "runs", report.runs)
        for verdict in ("holds", "does not hold", "inconclusive"):
            client.log_metric(
                rid, f"claims_{verdict.replace(' ', '_')}", sum(c.verdict == verdict for c in report.claims)
            )
        client.log_artifacts(rid, str(out), "report")
    except BaseException:
        client.set_terminated(rid, status="FAILED")
        raise
    client.set_terminated(rid, status="FINISHED")
    return rid
