"""The pure core: Mountain Car, feedback channels, discretizer, Q-table, agent rules, the compiled
kernel, and a run's settings and result. It imports nothing from the rest of mcq.
"""
