"""The twin as the robot: servos, load-cell board and cameras on the wire (``python -m hardware.emulator``)."""
