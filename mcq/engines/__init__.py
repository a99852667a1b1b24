"""The two training engines (Gymnasium loop and compiled kernel), bit-identical, and greedy
evaluation. They import only the core.
"""
