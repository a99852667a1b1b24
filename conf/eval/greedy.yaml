# Greedy evaluation during training (mcq/settings.py EvalSettings): every `every` episodes the
# current table is played greedily, without learning or exploring, from the same `starts` start
# states (MountainCar-v0's first resets after seeding it with `seed`) for every agent and seed.
# The defaults cost about as much as the training of the default run (python -m mcq.bench).
every: 100          # episodes between evaluations; 0 turns evaluation off
starts: 100         # start states per evaluation
seed: 1000000       # environment seed of the start states
threshold: 0.9      # share of starts reaching the goal that makes an evaluation successful
consecutive: 3      # successful evaluations in a row that count as a robust solve
