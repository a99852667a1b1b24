"""Optuna studies: each feedback modality tuned on its own, tracked in MLflow.

The paper compared modalities under one shared parameter set; a study asks how many episodes
each modality needs with its own parameters tuned. ``python -m mcq.study`` (:mod:`mcq.commands.study`).
"""

__all__: list[str] = []
