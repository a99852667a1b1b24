"""The command-line entry points (python -m mcq, mcq.study, mcq.report) and mcq's Hydra plugins."""
