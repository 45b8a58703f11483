"""Tip cameras: marker detection and stereo triangulation on frames rendered from the twin,
camera models against MuJoCo's own projection, checkerboard calibration on synthetic images,
and the capture path through the emulator's MJPEG server."""

import json
import math
import socket
import threading
import time

import cv2
import mujoco
import numpy as np
import pytest

from hardware.emulator.video import MJPEGServer, VirtualCameras
from hardware.vision import (
    Camera,
    CameraConfig,
    CameraError,
    CameraModel,
    CameraModelError,
    Frame,
    MarkerConfig,
    StereoTracker,
    detect_marker,
    triangulate,
)
from hardware.vision import calibration as calib
from tdcr_twin.robot import preset
from tdcr_twin.sim.twin import Twin

# Shapes (tendon tensions [N]) at which the tip disk leaves at least half the marker ball in
# view of both cameras: straight, bends along x, along y and oblique, both segments.
VISIBLE_SHAPES = [
    [0, 0, 0, 0, 0, 0],
    [0, 4.0, 0, 0, 0, 6.3],
    [0, 0, 1.6, 3.2, 0, 0],
    [0, 0, 11.8, 7.7, 0, 0],
    [6.5, 0, 0, 0, 0, 2.2],
    [0, 0, 6.3, 0, 3.7, 0],
    [0, 7.7, 0, 6.8, 0, 0],
]
WIDTH, HEIGHT = 1280, 960  # the scene's offscreen buffer: about 0.9 mm per pixel at the tip


@pytest.fixture(scope="module")
def rig():
    twin = Twin(preset("default"), scene=True)
    cams = VirtualCameras(twin, width=WIDTH, height=HEIGHT)
    yield twin, cams
    cams.close()


class Frames:
    """A frame source with Camera's read(timeout_s) that hands out prepared frames."""

    def __init__(self, *frames):
        self.frames = list(frames)

    def read(self, timeout_s):
        return self.frames.pop(0) if self.frames else None


def _shape(twin, tensions):
    twin.set_tensions(np.asarray(tensions, dtype=float))
    assert twin.settle().converged


def test_triangulated_marker_within_a_millimetre(rig):
    twin, cams = rig
    models = cams.models()
    m = [models["cam_xz"], models["cam_yz"]]
    errors = []
    for T in VISIBLE_SHAPES:
        _shape(twin, T)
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


def _cover(image, model, centre_m, radius_m, fraction):
    """Paint the background over the lower ``fraction`` of the ball's image (something in front
    of it), returning a copy."""
    uv = model.project(centre_m[None])[0]
    r_px = model.K[1, 1] * radius_m / model.to_camera(centre_m[None])[0, 2]
    out = image.copy()
    top = int(round(uv[1] + r_px * (1 - 2 * fraction)))
    out[max(top, 0):int(uv[1] + r_px) + 3, int(uv[0] - r_px) - 3:int(uv[0] + r_px) + 4] = 0
    return out


def test_centroid_of_the_half_hidden_ball_is_biased_and_the_circle_is_not(rig):
    twin, cams = rig
    _shape(twin, VISIBLE_SHAPES[0])
    images = cams.render()
    model = cams.models()["cam_xz"]
    centre = cams.marker_position()
    truth = model.project(centre[None])[0]
    radius = float(twin.physics.model.ptr.geom_size[cams.marker_geom, 0])
    half = _cover(images["cam_xz"], model, centre, radius, 0.45)  # the lower 45 % hidden
    moments = detect_marker(half, MarkerConfig(centre="moments"))
    circle = detect_marker(half, MarkerConfig(centre="circle"))
    assert abs(circle[1] - truth[1]) < 1.0 < truth[1] - moments[1]
    assert abs(circle[0] - truth[0]) < 0.5


def test_hidden_or_missing_marker_gives_no_position(rig):
    twin, cams = rig
    models = cams.models()
    m = [models["cam_xz"], models["cam_yz"]]
    _shape(twin, VISIBLE_SHAPES[1])
    images = cams.render()
    centre = cams.marker_position()
    radius = float(twin.physics.model.ptr.geom_size[cams.marker_geom, 0])
    hidden = _cover(images["cam_xz"], m[0], centre, radius, 0.85)  # only a sliver left: refused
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
    models = cams.models()
    m = [models["cam_xz"], models["cam_yz"]]
    _shape(twin, VISIBLE_SHAPES[2])
    images = cams.render()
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


# --- camera models --------------------------------------------------------------------------------
def _gl_project(renderer, data, camera, points, width, height):
    """Pixels of world points through MuJoCo's OpenGL camera (the one mjr_render draws with):
    mono = average of the two eyes; glFrustum; viewport; rows flipped; pixel centres at integers."""
    renderer.update_scene(data, camera=camera)
    sc = renderer.scene
    cam = mujoco.mjv_averageCamera(sc.camera[0], sc.camera[1])
    pos, fwd, up = (np.array(v, dtype=float) for v in (cam.pos, cam.forward, cam.up))
    right = np.cross(fwd, up)
    d = np.asarray(points) - pos
    xe, ye, ze = d @ right, d @ up, -(d @ fwd)
    near, top, bottom = cam.frustum_near, cam.frustum_top, cam.frustum_bottom
    half = cam.frustum_width if cam.frustum_width > 0 else 0.5 * width / height * (top - bottom)
    left, rgt = cam.frustum_center - half, cam.frustum_center + half
    x_ndc = (2 * near * xe / -ze - (rgt + left)) / (rgt - left)
    y_ndc = (2 * near * ye / -ze - (top + bottom)) / (top - bottom)
    return np.stack([(x_ndc + 1) / 2 * width - 0.5, (1 - y_ndc) / 2 * height - 0.5], axis=1)


def test_from_mujoco_equals_mujocos_projection(rig):
    twin, cams = rig
    rng = np.random.default_rng(3)
    pts = rng.uniform([-0.25, -0.25, 0.0], [0.25, 0.25, 0.5], size=(50, 3))
    for name in ("cam_xz", "cam_yz", "cam_iso"):
        for w, h in ((1280, 960), (640, 480), (320, 240)):
            model = CameraModel.from_mujoco(cams.model, cams.data, name, w, h)
            np.testing.assert_allclose(model.project(pts), _gl_project(cams.renderer, cams.data, name, pts, w, h),
                                       atol=2e-3)
            np.testing.assert_allclose(model.P @ np.append(pts[0], 1.0) / (model.P @ np.append(pts[0], 1.0))[2],
                                       np.append(model.project(pts[:1])[0], 1.0), atol=1e-9)
    with pytest.raises(ValueError, match="no camera"):
        CameraModel.from_mujoco(cams.model, cams.data, "cam_top", 640, 480)


def test_rendered_ball_is_where_the_model_projects_it():
    """Pixel level: an unoccluded ball rendered by MuJoCo is centred on its projection (near
    the optical axis: off axis a sphere's outline is an ellipse whose centre lies outward of
    the centre's image, by 0.2 px for this ball 30 deg off axis, 0.03 px for the rig's marker)."""
    xml = """<mujoco><visual><quality offsamples="0" numstacks="64"/><headlight ambient="0.6 0.6 0.6"/></visual>
    <worldbody><camera name="c" pos="0.1 -1 0.2" xyaxes="1 0 0 0 0.2 1" fovy="50"/>
    <body name="b" mocap="true"><geom name="ball" type="sphere" size="0.03" rgba="1 0.85 0 1"/></body>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    r = mujoco.Renderer(m, 240, 320)
    try:
        for pos in ([0.1, 0.0, 0.2], [0.17, 0.1, 0.14], [0.02, -0.2, 0.27], [0.1031, 0.0, 0.2017]):
            d.mocap_pos[0] = pos
            mujoco.mj_forward(m, d)
            model = CameraModel.from_mujoco(m, d, "c", 320, 240)
            r.update_scene(d, camera="c")
            found = detect_marker(np.ascontiguousarray(r.render()[:, :, ::-1]), MarkerConfig(kernel_px=1))
            np.testing.assert_allclose(found, model.project(np.array([pos]))[0], atol=0.15)
    finally:
        r.close()


def test_camera_model_json_round_trip_and_clear_errors(rig, tmp_path):
    _, cams = rig
    model = cams.models()["cam_yz"]
    model = CameraModel(K=model.K, dist=[0.01, -0.002, 1e-4, 0.0, 0.0], R=model.R, t=model.t,
                        width=model.width, height=model.height)
    path = model.save(tmp_path / "cam.json", info={"rms_px": 0.1})
    back = CameraModel.load(path)
    for f in ("K", "dist", "R", "t"):
        np.testing.assert_array_equal(getattr(back, f), getattr(model, f))
    assert (back.width, back.height) == (model.width, model.height)
    pts = np.array([[0.05, 0.02, 0.3], [-0.1, 0.1, 0.2]])
    np.testing.assert_allclose(back.project(pts), model.project(pts))
    good = json.loads(path.read_text())
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    with pytest.raises(CameraModelError, match="bad.json: not valid JSON"):
        CameraModel.load(bad)
    for change, message in (({"K": [[1, 0], [0, 1]]}, r"K must have shape \(3, 3\)"),
                            ({"R": np.diag([1.0, 1.0, 2.0]).tolist()}, "R must be a rotation"),
                            ({"dist": [0, 0, "x", 0, 0]}, "dist must be numbers"),
                            ({"format": "something"}, "'format' must be"),
                            ({"width": 0}, "width must be an integer >= 1")):
        bad.write_text(json.dumps({**good, **change}))
        with pytest.raises(CameraModelError, match=message):
            CameraModel.load(bad)
    bad.write_text(json.dumps({k: v for k, v in good.items() if k != "t"}))
    with pytest.raises(CameraModelError, match=r"missing field\(s\) \['t'\]"):
        CameraModel.load(bad)
    with pytest.raises(CameraModelError, match="no such camera model file"):
        CameraModel.load(tmp_path / "none.json")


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


# --- calibration on synthetic images ------------------------------------------------------------
def _distort(x, y, d):
    k1, k2, p1, p2, k3 = d
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
    return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)


_RAYS: dict = {}


def _pixel_rays(K, dist, size, samples):
    """(samples^2, h, w, 3) camera-frame ray directions (x, y, 1) through sub-pixel samples:
    the distortion undone by fixed-point iteration (cached: the same for every view)."""
    key = (K.tobytes(), np.asarray(dist, dtype=float).tobytes(), size, samples)
    if key not in _RAYS:
        w, h = size
        v0, u0 = np.mgrid[0:h, 0:w].astype(float)
        offsets = (np.arange(samples) + 0.5) / samples - 0.5
        rays = []
        for du in offsets:
            for dv in offsets:
                xd = (u0 + du - K[0, 2]) / K[0, 0]
                yd = (v0 + dv - K[1, 2]) / K[1, 1]
                x, y = xd.copy(), yd.copy()
                for _ in range(20):
                    fx, fy = _distort(x, y, dist)
                    x, y = x + (xd - fx), y + (yd - fy)
                rays.append(np.stack([x, y, np.ones_like(x)], axis=-1))
        _RAYS[key] = np.array(rays)
    return _RAYS[key]


def _render_board(K, dist, R_cb, t_cb, board, size, samples=2):
    """A checkerboard image of our own: each pixel's sub-pixel rays (``_pixel_rays``)
    intersected with the board plane z = 0 of the board frame (p_cam = R_cb p_board + t_cb);
    dark squares where floor(x/s) + floor(y/s) is even, a one-square white margin, grey
    beyond, averaged over the samples, a little noise."""
    rays = _pixel_rays(K, dist, size, samples) @ R_cb  # directions in the board frame
    origin = -R_cb.T @ t_cb  # camera centre in the board frame
    s = -origin[2] / rays[..., 2]
    ix = np.floor((origin[0] + s * rays[..., 0]) / board.square_m)
    iy = np.floor((origin[1] + s * rays[..., 1]) / board.square_m)
    on = (ix >= -1) & (ix < board.cols) & (iy >= -1) & (iy < board.rows)
    margin = (ix >= -2) & (ix < board.cols + 1) & (iy >= -2) & (iy < board.rows + 1)
    val = np.where(margin & (s > 0), 225.0, 120.0)
    val = np.where(on & (s > 0) & ((ix + iy) % 2 == 0), 25.0, val)
    img = val.mean(axis=0)
    noise = np.random.default_rng(int(1e3 * abs(t_cb).sum())).normal(0.0, 1.5, img.shape)
    return np.clip(img + noise, 0, 255).astype(np.uint8)


def _rot(ax, ay, az):
    return cv2.Rodrigues(np.array([ax, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.0, ay, 0.0]))[0] \
        @ cv2.Rodrigues(np.array([0.0, 0.0, az]))[0]


@pytest.fixture(scope="module")
def synthetic_views():
    board = calib.Board(9, 6, 0.025)
    K = np.array([[610.0, 0.0, 323.5], [0.0, 607.0, 236.0], [0.0, 0.0, 1.0]])
    dist = np.array([-0.12, 0.05, 0.0008, -0.0005, 0.0])
    rng = np.random.default_rng(11)
    centre = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * board.square_m
    poses = []
    for _ in range(9):
        R_cb = _rot(*rng.uniform(-0.45, 0.45, 2), rng.uniform(-0.3, 0.3))
        target = np.array([rng.uniform(-0.06, 0.06), rng.uniform(-0.05, 0.05), rng.uniform(0.42, 0.6)])
        poses.append((R_cb, target - R_cb @ centre))
    images = [_render_board(K, dist, R, t, board, (640, 480)) for R, t in poses]
    return board, K, dist, poses, images


def test_calibration_recovers_known_intrinsics_and_extrinsics(synthetic_views, tmp_path):
    board, K, dist, poses, images = synthetic_views
    # the camera in the base frame, and the board frame in the base frame for the pose view
    R_cam = _rot(-1.2, 0.3, 0.1)
    t_cam = np.array([0.02, 0.1, 0.9])
    R_cb, t_cb = poses[0]
    board_R, board_t = R_cam.T @ R_cb, R_cam.T @ (t_cb - t_cam)
    result = calib.calibrate(images[1:], images[0], board, board_R, board_t, max_rms_px=0.5)
    model = result.model
    # tolerances: focal lengths 0.5 %, principal point 1.5 px, k1 0.02, pixel error of the
    # recovered distortion over the area the boards covered 0.3 px; camera centre 2 mm,
    # rotation 0.2 deg
    np.testing.assert_allclose(np.diag(model.K)[:2], np.diag(K)[:2], rtol=5e-3)
    np.testing.assert_allclose(model.K[:2, 2], K[:2, 2], atol=1.5)
    assert abs(model.dist[0] - dist[0]) < 0.02
    corners = np.array([[100.0, 80.0], [540.0, 80.0], [100.0, 400.0], [540.0, 400.0], [320.0, 240.0]])
    truth = CameraModel(K=K, dist=dist, R=R_cam, t=t_cam, width=640, height=480)
    np.testing.assert_allclose(model.undistort(corners), truth.undistort(corners), atol=0.3)
    assert np.linalg.norm(model.centre_m - truth.centre_m) < 2e-3
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(model.R @ R_cam.T)[0]))
    assert angle < 0.2
    assert result.intrinsic_rms_px < 0.2 and result.extrinsic_rms_px < 0.2 and result.n_views == 9
    # a bound it cannot meet is refused, saying what it got
    with pytest.raises(calib.CalibrationError, match=r"RMS reprojection error 0\.\d+ px > 0\.001 px"):
        calib.calibrate(images[1:], images[0], board, board_R, board_t, max_rms_px=0.001)
    # a board size that is not in the images
    with pytest.raises(calib.CalibrationError, match="board was found in 0 of"):
        calib.calibrate_intrinsics(images, calib.Board(8, 5, 0.025))

    # the command line (python -m hardware.calibrate cameras), from saved images
    from hardware.calibrate import main

    shots = tmp_path / "shots"
    shots.mkdir()
    for k, img in enumerate(images[1:]):
        cv2.imwrite(str(shots / f"view_{k:02d}.png"), img)
    cv2.imwrite(str(shots / "pose.png"), images[0])
    pose_file = tmp_path / "pose.json"
    pose_file.write_text(json.dumps({"R": board_R.tolist(), "t_m": board_t.tolist()}))
    out = tmp_path / "cam.json"
    args = ["cameras", "--images", str(shots), "--board", "9x6", "--square-m", "0.025", "--board-pose", str(pose_file)]
    assert main([*args, "--out", str(out)]) == 0
    saved = CameraModel.load(out)
    np.testing.assert_allclose(saved.K, model.K, rtol=1e-9)
    assert json.loads(out.read_text())["info"]["n_views"] == 9


def test_the_cameras_command_refuses_bad_input_and_writes_nothing(synthetic_views, tmp_path, capsys):
    """A folder without its pose view (exit 1), a malformed board pose, a bad board, no image
    source (exit 2, argparse's message) and no subcommand at all: each said, no file written."""
    from hardware.calibrate import main

    board, _, _, _, images = synthetic_views
    shots = tmp_path / "shots"
    shots.mkdir()
    for k, img in enumerate(images[1:4]):
        cv2.imwrite(str(shots / f"view_{k:02d}.png"), img)
    pose_file = tmp_path / "pose.json"
    pose_file.write_text(json.dumps({"R": np.eye(3).tolist(), "t_m": [0.0, 0.0, 0.3]}))
    out = tmp_path / "cam.json"
    args = ["cameras", "--images", str(shots), "--board", "9x6", "--square-m", "0.025", "--board-pose", str(pose_file)]
    assert main([*args, "--out", str(out)]) == 1
    assert "no pose.png/pose.jpg; name the pose view with --pose-image" in capsys.readouterr().err
    for argv, message in (([*args[:4], "9-6", *args[5:]], "board must be COLSxROWS inner corners"),
                          (["cameras", *args[3:]], "one of the arguments --camera --images is required")):
        with pytest.raises(SystemExit) as exc:
            main([*argv, "--out", str(out)])
        assert exc.value.code == 2 and message in capsys.readouterr().err, argv
    pose_file.write_text(json.dumps({"R": [[1, 0], [0, 1]], "t_m": [0, 0, 0]}))
    with pytest.raises(SystemExit) as exc:
        main([*args, "--out", str(out)])
    assert exc.value.code == 2 and "R must be 3x3" in capsys.readouterr().err
    assert not out.exists()
    assert main([]) == 2 and "usage: python -m hardware.calibrate {cameras,loadcells}" in capsys.readouterr().err


def test_board_frame_does_not_flip_with_the_view(synthetic_views):
    """The same board seen upside down keeps its frame: corner 0 follows the dark end square."""
    board, K, _, poses, _ = synthetic_views
    R_cb, t_cb = poses[2]
    flip = _rot(0.0, 0.0, math.pi)
    centre = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * board.square_m
    R2 = flip @ R_cb
    t2 = R_cb @ centre + t_cb - R2 @ centre  # turned half round about the board's centre in the image
    for R, t in ((R_cb, t_cb), (R2, t2)):
        img = _render_board(K, np.zeros(5), R, t, board, (640, 480))
        corners = calib.find_corners(img, board)
        rvec = cv2.Rodrigues(R)[0]
        expected, _ = cv2.projectPoints(board.object_points(), rvec, t, K, np.zeros(5))
        np.testing.assert_allclose(corners, expected.reshape(-1, 2), atol=0.3)


# --- capture through the emulator's MJPEG server --------------------------------------------------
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


def test_stereo_tracker_end_to_end_through_the_emulator(rig):
    """Rendered frames -> JPEG over HTTP -> Camera -> StereoTracker: the tip within 1.5 mm."""
    twin, cams = rig
    _shape(twin, VISIBLE_SHAPES[3])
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


def test_calibration_of_a_mujoco_camera_matches_from_mujoco():
    """Checkerboard views rendered by MuJoCo (a test-only scene: dark box squares on a white
    plate, on a mocap body) calibrate to the camera that ``from_mujoco`` describes."""
    board = calib.Board(9, 6, 0.025)
    s = board.square_m
    squares = "".join(f'<geom type="box" size="{s / 2} {s / 2} 0.0005" pos="{(i + 0.5) * s} {(j + 0.5) * s} -0.0005" '
                      'rgba="0.05 0.05 0.05 1"/>'
                      for i in range(-1, board.cols) for j in range(-1, board.rows) if (i + j) % 2 == 0)
    plate = (f'<geom type="box" size="{(board.cols + 3) * s / 2} {(board.rows + 3) * s / 2} 0.001" '
             f'pos="{(board.cols - 1) * s / 2} {(board.rows - 1) * s / 2} 0.0006" rgba="0.9 0.9 0.9 1"/>')
    xml = f"""<mujoco><visual><quality offsamples="8"/><global offwidth="640" offheight="480"/>
      <headlight ambient="0.7 0.7 0.7" diffuse="0.3 0.3 0.3" specular="0 0 0"/></visual>
      <worldbody><camera name="cam" pos="0.05 -0.6 0.25" xyaxes="1 0 0 0 0.4 1" fovy="48"/>
      <body name="board" mocap="true">{plate}{squares}</body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    truth = CameraModel.from_mujoco(m, d, "cam", 640, 480)
    rng = np.random.default_rng(2)
    centre = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * s
    renderer = mujoco.Renderer(m, 480, 640)
    images, poses = [], []
    try:
        for _ in range(9):
            R_cb = _rot(*rng.uniform(-0.4, 0.4, 2), rng.uniform(-0.3, 0.3))
            target = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.45, 0.6)])
            t_cb = target - R_cb @ centre
            board_R, board_t = truth.R.T @ R_cb, truth.R.T @ (t_cb - truth.t)  # the board in the base frame
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, board_R.ravel())
            d.mocap_pos[0], d.mocap_quat[0] = board_t, quat
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera="cam")
            images.append(np.ascontiguousarray(renderer.render()[:, :, ::-1]))
            poses.append((board_R, board_t))
    finally:
        renderer.close()
    result = calib.calibrate(images[1:], images[0], board, *poses[0], max_rms_px=0.5)
    model = result.model
    # measured: fx 0.26 %, principal point 0.9 px, camera centre 2.4 mm, rotation 0.12 deg
    np.testing.assert_allclose(np.diag(model.K)[:2], np.diag(truth.K)[:2], rtol=6e-3)
    np.testing.assert_allclose(model.K[:2, 2], truth.K[:2, 2], atol=2.0)
    assert np.linalg.norm(model.centre_m - truth.centre_m) < 5e-3
    assert np.degrees(np.linalg.norm(cv2.Rodrigues(model.R @ truth.R.T)[0])) < 0.3
    # points 0.5 m in front of the camera that it sees across its image
    uv = np.array([[120.0, 90.0], [520.0, 90.0], [320.0, 240.0], [120.0, 390.0], [520.0, 390.0]])
    rays = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(truth.K).T
    pts = (0.5 * rays - truth.t) @ truth.R  # p_base = R^T (p_cam - t)
    np.testing.assert_allclose(truth.project(pts), uv, atol=1e-9)
    np.testing.assert_allclose(model.project(pts), uv, atol=1.0)


def test_the_vision_package_hands_on_its_names_and_loads_mujoco_only_when_asked():
    import subprocess
    import sys

    import hardware.vision as vision
    from hardware.vision import camera_model, capture, marker, stereo

    for module in (capture, marker, camera_model, stereo):
        for name in module.__all__:
            assert getattr(vision, name) is getattr(module, name), name
    assert set(vision.__all__) == {n for m in (capture, marker, camera_model, stereo) for n in m.__all__}
    # a camera model from a file, the tracker and the emulator's video need no MuJoCo until from_mujoco runs
    code = ("import sys, hardware.vision, hardware.vision.calibration, hardware.emulator.video, hardware.rig; "
            "sys.exit(int('mujoco' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
