# Gymnasium's MountainCar-v0 with its own 200-step time limit.
id: MountainCar-v0
max_episode_steps: 200
