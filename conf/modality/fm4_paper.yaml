# The paper code's FM4 channel defect: it passed (x, v) and broadcast x's bounds over both,
# so velocity was still seen, squeezed into a few of x's bins. Set beside fm4 (x only).
# What it reproduces is that defect only: the agent keeps mcq's goal step (target
# agent.goal_reward, no bootstrap; the paper code bootstrapped from max Q(s') there) and
# mcq's clipped bins (the paper code did not clip; it matters only at x = 0.6, past the goal).
name: fm4_paper
channels: [x, v]
bounds:
  v: [-1.2, 0.6]
