"""tdcr-twin on the physical arm: the main board over serial (six Dynamixel AX-12A servos and
the load-cell board, Protocol 1.0), two USB cameras tracking the tip, the cascade controller
of the paper's Figure 11 with its safety layer, and an emulator that puts the MuJoCo twin
behind the same serial port and cameras.

    protocol        Protocol 1.0 packets (checksums, parsing) for the emulator side and tests
    servos          the servo bus through the official dynamixel-sdk, tick/angle/length maps
    loadcells       the load-cell board (ID 100) and its per-cell calibration
    cameras         OpenCV cameras, marker segmentation, calibration, triangulation
    safety          limits, watchdogs and trips
    rig             one robot: bus + board + cameras behind the plant interface
    run             python -m hardware.run: the cascade loop, logging, plots
    emulator        python -m hardware.emulator: the twin as the robot

Imports ``tdcr_twin.control`` and the NumPy policy runner, never ``training``.
"""
