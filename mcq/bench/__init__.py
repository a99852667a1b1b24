"""``python -m mcq.bench``: speed measured, never asserted."""
