"""One ``MlflowClient`` per tracking URI per process.

Every ``MlflowClient(...)`` resolves its URI and builds its tracking, tracing and registry
clients anew (about 25 ms each on the 2-core development machine, most of it in
MLflow's store registry), and a sweep's jobs, a study's trials or a worker's runs all log
to the same store from one process. The client keeps no per-run state (mcq never uses
MLflow's global active run), so one is safely shared by every run of a process.
"""

from __future__ import annotations

import functools

__all__ = ["mlflow_client"]


@functools.cache
def mlflow_client(uri: str):
    """The process's client for ``uri`` (imports MLflow on the first call)."""
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)
