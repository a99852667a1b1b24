# Tabular Q-learning with epsilon-greedy exploration (the paper's Algorithm 1).
name: q_learning
alpha: 0.1            # learning rate, (0, 1]
gamma: 0.95           # discount, [0, 1]
epsilon: 0.95         # exploration of the first episode, [0, 1]
epsilon_decay: 0.35   # epsilon *= decay after every episode, (0, 1]
epsilon_min: 0.0      # floor of epsilon
q_init: [0.0, 2.0]    # initial values uniform in [low, high): the paper's optimistic start
goal_reward: 0.0      # target of the step that reaches the goal (no bootstrap)
max_table_mb: 256     # dense-table budget; above it 'auto' stores only visited states
table: auto           # auto, dense or sparse
