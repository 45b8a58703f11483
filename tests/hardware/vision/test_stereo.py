"""hardware/vision/stereo.py (and camera_model.triangulate): the marker triangulated from
the twin's two rendered views within a millimetre, the same through the StereoTracker; the
tracker's refusals (marker hidden or missing, rays that miss, frames apart, old, missing or of
another size); and end to end, rendered frames as JPEG over the emulator's MJPEG server,
through Camera into the tracker, within 1.5 mm."""

import threading
import time

import numpy as np
import pytest

from hardware.emulator.video import MJPEGServer
from hardware.vision import (
    Camera,
    CameraConfig,
    Frame,
    MarkerConfig,
    StereoTracker,
    detect_marker,
    triangulate,
)
from tests.hardware.vision.scenes import HEIGHT, VISIBLE_SHAPES, WIDTH, cover, shape


class Frames:
    """A frame source with Camera's read(timeout_s) that hands out prepared frames."""

    def __init__(self, *frames):
        self.frames = list(frames)

    def read(self, timeout_s):
        return self.frames.pop(0) if self.frames else None


def test_triangulated_marker_within_a_millimetre(rig):
    twin, cams = rig
    models = cams.models()
    m = [models["cam_xz"], models["cam_yz"]]
    errors = []
    for T in VISIBLE_SHAPES:
        shape(twin, T)
        images = cams.render()
        truth = cams.marker_position()
        np.testing.assert_allclose(truth, twin.fresh_data().geom_xpos[cams.marker_geom])
        uv = [detect_marker(images[n]) for n in ("cam_xz", "cam_yz")]
        assert all(p is not None for p in uv), f"marker not found at T = {T}"
        xyz, reproj = triangulate(m, uv)
        assert reproj.max() < 1.0
        errors.append(xyz - truth)
        # the same frames through the tracker
        now = time.monotonic()
        tracker = StereoTracker((Frames(Frame(images["cam_xz"], now, 7)), Frames(Frame(images["cam_yz"], now, 9))),
                                m, MarkerConfig(), max_age_s=5.0)
        reading = tracker.read()
        assert reading.valid and reading.reason == ""
        np.testing.assert_allclose(reading.tip_m, xyz)
        assert reading.seqs == (7, 9) and reading.t_s == now
    err = np.linalg.norm(errors, axis=1)
    rms = float(np.sqrt(np.mean(err ** 2)))
    assert rms < 1.0e-3, f"RMS {rms * 1e3:.2f} mm"
    assert err.max() < 1.5e-3


def rendered(twin, cams, tensions):
    """The two cameras' models (xz first) and their frames of the twin settled under ``tensions``."""
    models = cams.models()
    shape(twin, tensions)
    return [models["cam_xz"], models["cam_yz"]], cams.render()


def test_hidden_or_missing_marker_gives_no_position(rig):
    twin, cams = rig
    m, images = rendered(twin, cams, VISIBLE_SHAPES[1])
    centre = cams.marker_position()
    radius = float(twin.physics.model.ptr.geom_size[cams.marker_geom, 0])
    hidden = cover(images["cam_xz"], m[0], centre, radius, 0.85)  # only a sliver left: refused
    now = time.monotonic()
    r = StereoTracker((Frames(Frame(hidden, now, 1)), Frames(Frame(images["cam_yz"], now, 1))), m).read()
    assert not r.valid and "marker not found" in r.reason and np.isnan(r.tip_m).all()
    # no marker in the picture at all (its geom group switched off in one camera)
    cams.option.geomgroup[1] = 0
    try:
        no_marker = cams.render()
    finally:
        cams.option.geomgroup[1] = 1
    assert detect_marker(no_marker["cam_yz"]) is None
    now = time.monotonic()
    r = StereoTracker((Frames(Frame(images["cam_xz"], now, 1)), Frames(Frame(no_marker["cam_yz"], now, 1))), m).read()
    assert not r.valid and "camera 1" in r.reason and "marker not found" in r.reason
    assert np.isfinite(r.uv_px[0]).all() and np.isnan(r.uv_px[1]).all() and np.isnan(r.tip_m).all()


def test_tracker_refuses_inconsistent_late_or_missing_frames(rig):
    twin, cams = rig
    m, images = rendered(twin, cams, VISIBLE_SHAPES[2])
    a, b = images["cam_xz"], images["cam_yz"]
    now = time.monotonic()
    # one view shifted by 15 px: the two rays miss each other
    shifted = np.roll(b, 15, axis=0)
    r = StereoTracker((Frames(Frame(a, now, 1)), Frames(Frame(shifted, now, 1))), m, max_reprojection_px=3.0).read()
    assert not r.valid and "reprojection" in r.reason and r.reprojection_px.max() > 3.0
    # frames 80 ms apart
    r = StereoTracker((Frames(Frame(a, now, 1)), Frames(Frame(b, now + 0.08, 1))), m, max_skew_s=0.05).read()
    assert not r.valid and "apart" in r.reason and r.t_s == now
    # frames a second old
    r = StereoTracker((Frames(Frame(a, now - 1.0, 1)), Frames(Frame(b, now - 1.0, 1))), m, max_age_s=0.25).read()
    assert not r.valid and "old" in r.reason
    # a camera that times out
    r = StereoTracker((Frames(Frame(a, now, 1)), Frames()), m, timeout_s=0.01).read()
    assert not r.valid and "camera 1" in r.reason and "no new frame" in r.reason and r.seqs == (1, -1)
    # a frame of another size than the model
    r = StereoTracker((Frames(Frame(a, now, 1)), Frames(Frame(b[::2, ::2].copy(), now, 1))), m).read()
    assert not r.valid and "camera model is for" in r.reason
    with pytest.raises(ValueError):
        StereoTracker((Frames(), Frames()), m, max_skew_s=0)
    with pytest.raises(ValueError):
        StereoTracker((Frames(),), m[:1])


def test_stereo_tracker_end_to_end_through_the_emulator(rig):
    """Rendered frames -> JPEG over HTTP -> Camera -> StereoTracker: the tip within 1.5 mm."""
    twin, cams = rig
    shape(twin, VISIBLE_SHAPES[3])
    images = cams.render()
    truth = cams.marker_position()
    models = cams.models()
    with MJPEGServer(("cam_xz", "cam_yz"), jpeg_quality=95) as server:
        stop = threading.Event()

        def publisher():  # publishes the frames rendered in this (the twin's) thread
            while not stop.is_set():
                for name in server.names:
                    server.publish(name, images[name])
                stop.wait(0.03)

        pub = threading.Thread(target=publisher, daemon=True)
        pub.start()
        try:
            cfgs = [CameraConfig(server.url(n), width=WIDTH, height=HEIGHT, name=n) for n in ("cam_xz", "cam_yz")]
            with Camera(cfgs[0]) as a, Camera(cfgs[1]) as b:
                # no age limit: the controller's 0.25 s (tested on prepared frames above) also
                # judges how fast a busy machine decodes and triangulates; these frames hold still
                tracker = StereoTracker((a, b), (models["cam_xz"], models["cam_yz"]), max_age_s=60.0)
                readings = [tracker.read() for _ in range(3)]
        finally:
            stop.set()
            pub.join()
    for r in readings:
        assert r.valid, r.reason
        assert np.linalg.norm(r.tip_m - truth) < 1.5e-3
