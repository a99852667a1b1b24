"""MLflow: opening a store, one run's lifecycle, its artifacts, and one tracked training run."""
