# Root config of one training run. Groups: env, modality, discretizer, agent, eval.
# Every key is documented where its dataclass is declared (mcq/settings.py).
defaults:
  - env: mountain_car
  - modality: fm0
  - discretizer: uniform
  - agent: q_learning
  - eval: greedy
  - _self_

run:
  seed: 0                 # seeds the environment, exploration and initial Q-values
  max_episodes: 10000     # episodes at most
  wins_to_solve: 10       # consecutive wins that count as solved; the run stops there
  stats_every: 100        # window of the min/mean/max reward series (the paper used 2)
  record_every: 25        # keep every k-th episode's trajectory (and the last one's)
  snapshot_episodes: [400, 800, 1200]  # Q-table copies for the figures, clipped to the run
  solve_rule: streak      # streak (wins_to_solve in a row, the paper's), greedy (eval.consecutive evaluations >= eval.threshold), none

engine: auto              # fast (compiled kernel), gym (the reference loop around Gymnasium), auto: fast when it can

tracking:
  uri: ${oc.env:MLFLOW_TRACKING_URI,sqlite:///mlflow.db}  # MLflow store (relative to the launch dir)
  experiment: mcq
  enabled: true
  tags: {}                # extra MLflow tags (experiment overlays set experiment: <name>)
  figures: true           # draw and log the run's figures
  series_every: 1         # log every k-th episode of episode_reward/epsilon (artifacts keep all)

hydra:
  job:
    chdir: false
