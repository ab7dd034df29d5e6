"""``python -m hardware.emulator``: serve an emulated bus (:func:`hardware.emulator.cli.main`)."""

import sys

from hardware.emulator.cli import main

sys.exit(main())
