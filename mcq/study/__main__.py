"""``python -m mcq.study``: see :mod:`mcq.commands.study`."""

import sys

from mcq.commands.study import main

if __name__ == "__main__":
    sys.exit(main())
