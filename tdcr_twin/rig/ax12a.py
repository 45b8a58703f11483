"""The Dynamixel AX-12A's facts the project uses, without the SDK: its control table
addresses (see hardware/PROTOCOL.md), its position geometry (ticks 0..1023 over 0..300
degrees), its moving-speed register, and the model of its position loop that the emulator's
servos and the log replay share (``position_loop_move``). ``hardware.bus.servos`` (the bus,
through the Dynamixel SDK), ``config``, the emulator and ``sim2real.identify`` read
them from here."""

import math

# control table (addresses used by the project)
ADDR_MODEL_NUMBER = 0
ADDR_ID = 3
ADDR_RETURN_DELAY = 5
ADDR_CW_ANGLE_LIMIT = 6
ADDR_CCW_ANGLE_LIMIT = 8
ADDR_STATUS_RETURN_LEVEL = 16
ADDR_TORQUE_ENABLE = 24
ADDR_CW_COMPLIANCE_MARGIN = 26
ADDR_CCW_COMPLIANCE_MARGIN = 27
ADDR_CW_COMPLIANCE_SLOPE = 28
ADDR_CCW_COMPLIANCE_SLOPE = 29
ADDR_GOAL_POSITION = 30
ADDR_MOVING_SPEED = 32
ADDR_TORQUE_LIMIT = 34
ADDR_PRESENT_POSITION = 36
ADDR_PRESENT_SPEED = 38
ADDR_PRESENT_LOAD = 40

AX12A_MODEL_NUMBER = 12
TICKS_MAX = 1023
RANGE_RAD = math.radians(300.0)  # ticks 0..1023 span 0..300 degrees
RAD_PER_TICK = RANGE_RAD / TICKS_MAX

TICKS_PER_RAD = 1.0 / RAD_PER_TICK

# speed (joint mode): the moving-speed register counts 0.111 rpm a unit, 0 = no speed control,
# the no-load maximum of 114 rpm at 12 V (datasheet)
RPM_PER_SPEED_UNIT = 0.111
NO_LOAD_SPEED_RAD_S = 114 * 2 * math.pi / 60
STALL_TORQUE_NM = 1.5  # AX-12A datasheet, at 12 V


def moving_speed_rad_s(register):
    """Shaft speed [rad/s] a moving-speed register value (0-1023, or an array of them) asks
    for: 0.111 rpm a unit, capped at the no-load speed, and 0 = the no-load speed."""
    import numpy as np

    reg = np.asarray(register, dtype=float)
    speed = np.where(reg == 0, NO_LOAD_SPEED_RAD_S,
                     np.minimum(reg * RPM_PER_SPEED_UNIT * 2 * math.pi / 60, NO_LOAD_SPEED_RAD_S))
    return float(speed) if speed.ndim == 0 else speed


def position_loop_move(error, margin, max_step):
    """One step of the AX-12A's position loop as the project models it (the emulator's servos
    and the log replay's ``ServoDrive``): the shaft holds still while its goal is within the
    compliance margin, and otherwise moves towards it by at most ``max_step`` (its speed times
    the step). ``error`` = goal - shaft; the three in one unit (ticks or rad); arrays broadcast."""
    import numpy as np

    e, step = np.asarray(error, dtype=float), np.asarray(max_step, dtype=float)
    return np.where(np.abs(e) > margin, np.clip(e, -step, step), 0.0)
