# @package _global_
# Short name of exp3_modalities.yaml: python -m mcq -m +experiment=exp3
defaults:
  - exp3_modalities
