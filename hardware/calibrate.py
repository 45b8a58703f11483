"""python -m hardware.calibrate cameras|loadcells ...: the rig's two calibrations.

    python -m hardware.calibrate cameras --camera /dev/video0 --board 9x6 --square-m 0.02 \\
        --board-pose board_pose.json --views 15 --out cam_xz.json
    python -m hardware.calibrate loadcells --port /dev/ttyUSB0 --known-n 9.81 --out loadcells.json

``cameras``: checkerboard intrinsics from several views, extrinsics in the robot's base frame
from one view of the board at a known pose (``hardware.vision.calibration``); ``loadcells``:
per-cell offset and gain from a tare and a known weight (``hardware.bus.loadcells``).
"""

from __future__ import annotations

import sys

USAGE = "usage: python -m hardware.calibrate {cameras,loadcells} ... (--help after either for its options)"


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-h", "--help"):
        print(USAGE)
        return 0
    if not argv or argv[0] not in ("cameras", "loadcells"):
        print(USAGE, file=sys.stderr)
        return 2
    if argv[0] == "cameras":
        from .vision.calibration import main as cameras

        return cameras(argv[1:])
    from .bus.loadcells import calibrate_main

    return calibrate_main(argv)


if __name__ == "__main__":
    sys.exit(main())
