"""``python -m mcq.study``: see :mod:`mcq.study.command`."""

import sys

from mcq.study.command import main

if __name__ == "__main__":
    sys.exit(main())
