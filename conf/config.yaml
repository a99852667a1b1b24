# Root config of one training run. Every key, its type, default and range is declared once,
# in the schema (mcq/settings.py, registered by it as schema/run); the groups below only choose values.
defaults:
  - schema: run
  - env: mountain_car
  - modality: fm0
  - discretizer: uniform
  - agent: q_learning
  - eval: greedy
  - _self_
  - override hydra/help: mcq

hydra:
  job:
    chdir: false
