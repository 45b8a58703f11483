"""hardware/vision/calibration.py: checkerboard calibration on synthetic images (ray-traced
here, with known intrinsics, distortion and pose) recovers the camera, the board frame does
not flip with the view, the ``python -m hardware.calibrate cameras`` command writes the model
and refuses bad input, and views rendered by MuJoCo calibrate to ``from_mujoco``'s camera."""

import json
import math

import cv2
import mujoco
import numpy as np
import pytest

from hardware.vision import CameraModel
from hardware.vision import calibration as calib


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
