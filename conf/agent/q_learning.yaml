# Tabular Q-learning with epsilon-greedy exploration (the paper's Algorithm 1), at the paper's
# parameters: the schema's defaults (mcq/core/settings.py, AgentSettings). Override any key, e.g.
# agent.alpha=0.2.
name: q_learning
