"""``python -m mcq.bench``: see :mod:`mcq.bench.command`."""

import sys

from mcq.bench.command import main

if __name__ == "__main__":
    sys.exit(main())
