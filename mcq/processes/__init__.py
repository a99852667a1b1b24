"""Signals as exceptions, so that a run's lifecycle sees Ctrl-C and SIGTERM."""
