"""mcq: does a tabular Q-learning agent learn MountainCar-v0 faster with more feedback channels?

The package is layered so that each layer only imports the ones below it:
pure core (channels, discretizer, q_table, agent_update) -> engines (gym_engine) ->
training (one run, returns a RunResult) -> tracking / figures / artifacts -> cli.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
