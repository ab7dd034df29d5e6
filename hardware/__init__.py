"""The hardware layer: Dynamixel buses, the tension-to-register mapping, streaming, and an
emulated bus (thesis 6.2.2-6.2.4 and 7.5 on servos; docs/hardware.md is the guide).

In data-path order: ``dynamixel/`` (the device layer: control tables, units, codec, wire
layout and packets, firmware model), ``robot``, ``mapping``, ``client`` / ``stream_bus`` /
``latency`` / ``telemetry_decode`` (the bus on the dynamixel-sdk), ``perform/``, ``telemetry``,
``stiffness``, ``capture``, ``emulator/``, ``rehearse_servo``, ``commands/``; ``testing`` and
``pytest_plugin`` for tests (docs/hardware.md, "Modules"). It consumes plans through the
BRep's public API and may use ``sim``; ``sim`` imports only ``aer_robot.hardware.dynamixel``.
"""
