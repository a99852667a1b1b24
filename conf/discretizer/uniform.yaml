# Uniform grid, as gymnasium.wrappers.DiscretizeObservation defines it; out-of-bound values clip.
# bins (10 per channel) and bounds (physical) default in the schema (DiscretizerSettings).
name: uniform
