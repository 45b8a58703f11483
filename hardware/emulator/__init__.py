"""The twin as the robot: servos, load-cell board and cameras on the wire (``python -m hardware.emulator``).

    from hardware.emulator import Emulator, Fault
"""

from .emulator import Emulator, Fault

__all__ = ["Emulator", "Fault"]
