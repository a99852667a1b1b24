# Root config of `python -m mcq.study`: a training run's config (config.yaml and its groups:
# env, modality, discretizer, agent) plus a study definition from studies/ under `study`.
# The definition says what is measured (space, seeds, objective, sampler, pruner, n_trials);
# the keys below say how this invocation runs it, and may change when a study is resumed.
defaults:
  - config
  - study: tuned
  - _self_
  - override schema: study   # a run's schema plus the study section

study:
  name: null              # Optuna study name; null: <definition>-<modality>, e.g. tuned-fm3
  storage: null           # SQLAlchemy URL; null: sqlite:///studies/storage/optuna.db (launch folder)
  workers: 1              # worker processes on this machine, each running Optuna's study.optimize
  heartbeat_seconds: 5    # a running trial's heartbeat interval (Optuna's heartbeat_interval)
  grace_seconds: 30       # a trial silent this long is failed and its parameters re-run (grace_period)
  evaluate_baseline: true # train the paper's fixed parameters on the same seeds for the final table
  compare: []             # e.g. [fm0,fm1,fm2,fm3,fm4]: compare those studies instead of optimising

tracking:
  experiment: mcq-studies # parent run per study, a nested child run per trial
