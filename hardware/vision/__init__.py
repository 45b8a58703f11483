"""The rig's two tip cameras, one module a job:

    capture        Camera, CameraConfig, Frame, CameraError: OpenCV capture, latest frame only
    marker         MarkerConfig, marker_mask, detect_marker: the tip marker's pixel in one image
    camera_model   CameraModel, CameraModelError, triangulate: base frame <-> pixels, two views
    stereo         TipReading, StereoTracker: the tip position from both cameras
    calibration    checkerboard calibration of one camera (``python -m hardware.calibrate cameras``)

    from hardware.vision import Camera, CameraConfig, CameraModel, MarkerConfig, StereoTracker
"""

from .camera_model import CameraModel, CameraModelError, triangulate
from .capture import Camera, CameraConfig, CameraError, Frame
from .marker import MarkerConfig, detect_marker, marker_mask
from .stereo import StereoTracker, TipReading

__all__ = [
    "CameraError",
    "CameraConfig",
    "Frame",
    "Camera",
    "MarkerConfig",
    "marker_mask",
    "detect_marker",
    "CameraModel",
    "CameraModelError",
    "triangulate",
    "TipReading",
    "StereoTracker",
]
