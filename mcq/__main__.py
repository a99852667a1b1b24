"""``python -m mcq``: see :mod:`mcq.cli`."""

import sys

from mcq.cli import main

sys.exit(main())
