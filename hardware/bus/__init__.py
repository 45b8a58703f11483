"""The serial main board and what talks over it (Dynamixel Protocol 1.0, one half-duplex line):

    protocol    the packet format: building, checksums, incremental parsing (SDK-free; the
                emulator's side of the wire and the byte-exact reference of the tests)
    servos      the six AX-12A servos through the official dynamixel-sdk (``ServoBus``), with
                the tick/angle/length maps (``ServoGeometry``)
    loadcells   the load-cell board (ID 100, hardware/PROTOCOL.md) on the same bus, and its
                per-cell calibration

Nothing is imported here, so that ``hardware.bus.protocol`` (the emulator's) does not load the
Dynamixel SDK: import the module you need.
"""
