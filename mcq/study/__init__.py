"""Optuna studies: each feedback modality tuned on its own, tracked in MLflow.

The paper compared modalities under one shared parameter set; a study asks instead how many
episodes each modality needs once its own parameters are tuned. ``python -m mcq.study`` is
the entry point (:mod:`mcq.study.command`); :mod:`mcq.study.runner` runs one invocation, and
each worker process is Optuna's own ``study.optimize`` (:mod:`mcq.study.worker`).
"""

__all__: list[str] = []
