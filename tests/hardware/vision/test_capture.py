"""hardware/vision/capture.py: the camera and marker configs validate themselves, a Camera
reads the emulator's MJPEG stream (frames in order, stamped on the monotonic clock) and times
out in a dropout, reconnecting after it, and a missing camera or stream fails fast with a clear
message."""

import socket
import threading
import time

import cv2
import numpy as np
import pytest

from hardware.emulator.video import MJPEGServer
from hardware.vision import Camera, CameraConfig, CameraError, MarkerConfig


def test_configs_validate_themselves():
    assert CameraConfig("2").source == 2 and CameraConfig(0).device_path == "/dev/video0"
    assert CameraConfig("http://127.0.0.1:1/cam_xz.mjpg").is_url
    for bad in (dict(source=-1), dict(source="camera"), dict(source=0, width=0), dict(source=0, fps=0.0),
                dict(source=0, fourcc="MJPEG"), dict(source=True)):
        with pytest.raises(ValueError):
            CameraConfig(**bad)
    for bad in (dict(hsv_low=(40, 0, 0), hsv_high=(30, 255, 255)), dict(hsv_high=(200, 255, 255)),
                dict(kernel_px=0), dict(min_area_px=10, max_area_px=5), dict(centre="mean")):
        with pytest.raises(ValueError):
            MarkerConfig(**bad)


def _test_image(k, w=320, h=240):
    img = np.full((h, w, 3), 40, np.uint8)
    cv2.putText(img, str(k), (20, 150), cv2.FONT_HERSHEY_SIMPLEX, 3.0, (255, 255, 255), 6)
    return img


def test_camera_reads_the_mjpeg_stream_and_times_out_in_dropout():
    server = MJPEGServer(("cam_xz", "cam_yz"))
    server.start()
    stop = threading.Event()

    def publisher():  # the emulator's physics thread
        k = 0
        while not stop.is_set():
            for name in server.names:
                server.publish(name, _test_image(k))
            k += 1
            stop.wait(0.02)

    pub = threading.Thread(target=publisher, daemon=True)
    pub.start()
    try:
        cfg = CameraConfig(server.url("cam_xz"), width=320, height=240, read_timeout_s=0.5)
        t_open = time.monotonic()
        with Camera(cfg) as cam:
            frames = [cam.read(2.0) for _ in range(10)]
            assert all(f is not None for f in frames)
            seqs, times = [f.seq for f in frames], [f.t_s for f in frames]
            assert np.all(np.diff(seqs) > 0) and np.all(np.diff(times) > 0)
            assert frames[-1].image.shape == (240, 320, 3) and frames[-1].image.dtype == np.uint8
            # stamped on the monotonic clock while the camera was open (an age bound would also
            # judge how fast a busy machine runs the test)
            assert t_open <= times[0] and times[-1] <= time.monotonic()
            server.dropout("cam_xz", True)
            time.sleep(0.2)
            cam.read(0.0)  # whatever arrived before the dropout
            t0 = time.monotonic()
            assert cam.read(0.4) is None
            assert 0.35 < time.monotonic() - t0 < 1.0
            server.dropout("cam_xz", False)
            back = cam.read(5.0)  # the grabber reconnects if the stall broke the stream
            assert back is not None and back.seq > seqs[-1]
            thread = cam._thread
        assert not thread.is_alive()
        with pytest.raises(CameraError, match="closed"):
            cam.read(0.1)
    finally:
        stop.set()
        pub.join()
        server.stop()
    with pytest.raises(ValueError, match="no stream"):
        server.url("cam_top")


def test_missing_camera_fails_fast_with_a_clear_message():
    """Fast: without waiting for the open timeout, here long (20 s), so that a busy machine's
    slow start of the capture back end is not mistaken for it."""
    timeout_s = 20.0
    t0 = time.monotonic()
    with pytest.raises(CameraError, match=r"/dev/video99.*plugged in"):
        Camera(CameraConfig("/dev/video99", open_timeout_s=timeout_s))
    with pytest.raises(CameraError, match=r"/dev/video99"):
        Camera(CameraConfig(99, open_timeout_s=timeout_s))
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"http://127.0.0.1:{port}/cam_xz.mjpg"
    with pytest.raises(CameraError, match=r"cannot open the stream http://127\.0\.0\.1:\d+/cam_xz\.mjpg.*running"):
        Camera(CameraConfig(url, open_timeout_s=timeout_s))
    assert time.monotonic() - t0 < timeout_s  # all three together in less than one timeout
