"""mcq's Hydra sweeper, installed as ``hydra_plugins.mcq_sweeper`` (``package-dir`` in pyproject.toml).

Hydra instantiates plugins only from its ``hydra_plugins`` namespace package; the source lives
here, inside ``mcq/``, and setuptools installs this folder under that namespace. Nothing in
mcq imports it as ``mcq.commands.hydra_plugins``.
"""
