"""The figures of a training run."""
