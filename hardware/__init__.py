"""The hardware layer: Dynamixel control tables, the bus client on the real dynamixel-sdk,
tension-to-register mapping, streaming and the emulated bus (to be built: see the issues
on streaming and on the emulated bus). It consumes plans through the BRep's public API."""
