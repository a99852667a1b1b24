# Greedy evaluation during training, at the schema's defaults (mcq/core/settings.py, EvalSettings):
# every 100 episodes the current table is played greedily, without learning or exploring, from
# the same 100 start states for every agent and seed; 0.9 of them reaching the goal three
# evaluations in a row is a robust solve. The defaults cost 0.4-0.85x the training time
# (python -m mcq.bench). Override any key, e.g. eval.every=0 (off) or eval.starts=50.
{}
