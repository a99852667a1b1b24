# Root config of one training run. Every key, its type, default and range is declared once,
# in the schema (mcq/core/settings.py, registered by mcq/config/schema.py as schema/run); the groups below only choose values.
defaults:
  - schema: run
  - env: mountain_car
  - modality: fm0
  - discretizer: uniform
  - agent: q_learning
  - eval: greedy
  - _self_
  - override hydra/help: mcq
  # No logging set-up per job (Hydra's default writes a log file into every job's folder,
  # which mcq never logs to); Python's own last-resort handler still shows warnings.
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  # Hydra's basic sweeper, composing a sweep's jobs from one composition per choice of config
  # groups instead of twice per job (mcq/commands/hydra_plugins, installed as hydra_plugins.mcq_sweeper)
  - override hydra/sweeper: cached
  # A sweep's jobs on every core: workers forked from the launching process once it has loaded
  # the kernel and composed, which inherit both; each logs its own runs
  # (mcq/commands/hydra_plugins/forked_launcher.py; hydra/launcher=basic runs them one after the other)
  - override hydra/launcher: forked

hydra:
  job:
    chdir: false
  output_subdir: null   # the resolved config is logged to MLflow (config.yaml); no .hydra/ folder per job
  callbacks:
    summary:   # a multirun's one closing summary (jobs, statuses, solved per configuration, UI command)
      _target_: mcq.commands.sweep_summary.SweepSummary
