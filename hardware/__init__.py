"""tdcr-twin on the physical arm: the main board over serial (six Dynamixel AX-12A servos and
the load-cell board, Protocol 1.0), two USB cameras tracking the tip, the cascade controller
of the paper's Figure 11 with its safety layer, and an emulator that puts the MuJoCo twin
behind the same serial port and cameras.

    config          the rig file (configs/rig.toml): servos, inner loop, safety, cameras
    ax12a           the AX-12A's control table and position geometry, without the SDK
    bus/            the serial main board and what talks over it:
      protocol        Protocol 1.0 packets (checksums, parsing) for the emulator side and tests
      servos          the servo bus through the official dynamixel-sdk, tick/angle/length maps
      loadcells       the load-cell board (ID 100, PROTOCOL.md) and its per-cell calibration
    vision/         the two tip cameras:
      capture         OpenCV cameras, latest frame only
      marker          the tip marker's segmentation
      camera_model    camera models (file, MuJoCo) and triangulation
      stereo          the stereo tip tracker
      calibration     checkerboard calibration of a camera
    calibrate       python -m hardware.calibrate cameras|loadcells: the two calibration commands
    safety          limits, watchdogs and trips
    cascade         the I/O-free cascade: MTJ + gain tuner -> tensions -> tension PI -> ticks
    rig             one robot: bus + board + cameras, closed with the torque off
    run             python -m hardware.run: the cycle, its phases, signals, outputs
    log             the per-cycle log: its columns (the one schema), writer and readers
    emulator        python -m hardware.emulator: the twin as the robot

Imports ``tdcr_twin`` (the controllers, the twin for the emulator, the paths and the evaluation), never
``sim2real``, ``training`` or ``bench`` (tests/test_layers.py).
"""
