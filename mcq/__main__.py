"""``python -m mcq``: see :mod:`mcq.cli`."""

import sys

from mcq.signals import run_command


def _main() -> int:
    from mcq.cli import main

    return main()


sys.exit(run_command(_main, "mcq"))
