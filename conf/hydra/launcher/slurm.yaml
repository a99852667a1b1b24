# @package hydra.launcher
# Slurm through submitit (pip install -e '.[slurm]'): every job of a sweep is one task of a
# Slurm job array, on whichever node Slurm gives it. Tasks need the same checkout (installed
# editable) and one tracking server (tracking.uri=http://host:port; see the README, "Many machines").
#
#   python -m mcq -m hydra/launcher=slurm hydra.launcher.partition=cpu +experiment=exp3 \
#       tracking.uri=http://mlflow-host:5000
defaults:
  - submitit_slurm

timeout_min: 60          # one run of up to 10,000 episodes takes seconds; the rest is start-up
cpus_per_task: 1         # the kernel is single-threaded
tasks_per_node: 1
mem_gb: 2                # the largest run mcq accepts by default (FM3, 25 bins, sparse) peaks near 200 MB
array_parallelism: 64    # tasks of the array running at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
