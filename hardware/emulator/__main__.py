"""``python -m aer_robot.hardware.emulator``: serve an emulated bus
(:func:`aer_robot.hardware.emulator.cli.main`)."""

import sys

from aer_robot.hardware.emulator.cli import main

sys.exit(main())
