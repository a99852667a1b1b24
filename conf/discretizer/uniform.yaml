# Uniform grid, as gymnasium.wrappers.DiscretizeObservation defines it; out-of-bound values clip.
name: uniform
bins: 10          # one int for every channel, or a list with one per channel
bounds: physical  # physical: env bounds and the tightest one-step bounds for dx, dv; paper: the paper code's doubled deltas
