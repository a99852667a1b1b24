"""Optuna studies: each feedback modality tuned on its own, tracked in MLflow.

The paper compared modalities under one shared parameter set; a study asks instead how many
episodes each modality needs once its own parameters are tuned. ``python -m mcq.study`` is
the entry point (:mod:`mcq.study.command`). Each concept has its file:

- :mod:`~mcq.study.definition`: what a study is (a YAML file in ``studies/``), validated;
- :mod:`~mcq.study.options`: how one invocation runs it (storage, workers, heartbeat);
- :mod:`~mcq.study.search_space`: the tuned keys and how a trial's values enter a config;
- :mod:`~mcq.study.sampler`, :mod:`~mcq.study.pruner`: Optuna's algorithms, by name;
- :mod:`~mcq.study.objective`: episodes to solve over a trial's seeds, reported per seed;
- :mod:`~mcq.study.storage`, :mod:`~mcq.study.trial_budget`, :mod:`~mcq.study.heartbeat`:
  the shared Optuna storage, exactly ``n_trials`` trials across workers, stale trials;
- :mod:`~mcq.study.worker`: one process's ask/run/tell loop;
- :mod:`~mcq.study.tracking`: the MLflow parent run and one lean child run per trial;
- :mod:`~mcq.study.baseline`, :mod:`~mcq.study.summary`, :mod:`~mcq.study.comparison`:
  the paper's parameters on the same seeds, the final table, modalities side by side;
- :mod:`~mcq.study.runner`: one study from start (or resume) to its final table.
"""

__all__: list[str] = []
