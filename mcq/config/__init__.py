"""From a Hydra config to checked settings: the schema registered with Hydra, one-line errors, the
up-front sweep check, the memory preflight.
"""
