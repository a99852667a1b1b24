# FM0, the baseline: the environment's own observation.
name: fm0
channels: [x, v]
