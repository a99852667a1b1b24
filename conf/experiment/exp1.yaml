# @package _global_
# Short name of exp1_grid.yaml: python -m mcq -m +experiment=exp1
defaults:
  - exp1_grid
