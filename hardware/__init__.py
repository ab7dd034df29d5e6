"""The hardware layer: Dynamixel buses, the tension-to-register mapping, streaming, and an
emulated bus (thesis 6.2.2-6.2.4 and 7.5 on servos; docs/hardware.md is the guide).

Modules, in data-path order:

- :mod:`hardware.control_table` - every model's control table as typed data (e-Manual)
- :mod:`hardware.units` - SI <-> register units, as tested pairs
- :mod:`hardware.protocol` - the Protocol 1.0 / 2.0 packet codec (CRC, checksum, stuffing)
- :mod:`hardware.robot` - servo IDs, models, mounting and bus settings of a robot config
- :mod:`hardware.layout` - what is streamed per cycle, sync groups, the bus budget
- :mod:`hardware.mapping` - (angle, tension, damping) -> Goal Position, P/D gains, effort
- :mod:`hardware.client` - the bus client on the unmodified dynamixel-sdk; set-up; cycles
- :mod:`hardware.perform` - preparing a plan (``prepare``), the watch (``watch``) and the
  fixed-rate streaming loop (``performer``) with its soft start/stop, limits and watchdog
- :mod:`hardware.telemetry` - the append-only performance log, its reader and plot
- :mod:`hardware.stiffness`, :mod:`hardware.capture` - stiffness calibration; pose capture
- :mod:`hardware.firmware`, :mod:`hardware.emulator` (its ``servo``, ``plant``, ``faults``,
  ``dispatch``, ``transport``, ...) - the emulated bus on a pseudo-terminal
- :mod:`hardware.rehearse_servo` - servo-mode rehearsal through the same firmware model
- :mod:`hardware.cli` - the ``aer`` subcommands; :mod:`hardware.pytest_plugin`,
  :mod:`hardware.testing` - fixtures and bench rigs

It consumes plans through the BRep's public API and may use ``sim`` (MuJoCo models,
validation records); neither ``aer_robot`` nor ``sim`` imports it.
"""
