# @package _global_
# Short name of exp2_decay.yaml: python -m mcq -m +experiment=exp2
defaults:
  - exp2_decay
