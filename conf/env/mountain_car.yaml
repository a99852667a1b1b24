# Gymnasium's MountainCar-v0 with its own 200-step time limit (the schema's defaults, EnvSettings).
id: MountainCar-v0
