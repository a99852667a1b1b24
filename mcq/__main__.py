"""``python -m mcq``: see :mod:`mcq.commands.run`."""

import sys

from mcq.commands.run import main

sys.exit(main())
