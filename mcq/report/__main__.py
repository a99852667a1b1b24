"""``python -m mcq.report``: see :mod:`mcq.commands.report`."""

import sys

from mcq.commands.report import main

if __name__ == "__main__":
    sys.exit(main())
