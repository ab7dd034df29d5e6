"""``python -m aer_robot.cli``: the ``aer`` command (thesis 7.1's workflow on one line)."""

import sys

from aer_robot.cli import main

sys.exit(main())
