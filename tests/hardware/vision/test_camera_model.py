"""hardware/vision/camera_model.py: ``CameraModel.from_mujoco`` projects as MuJoCo's own
OpenGL camera does (and a rendered ball is centred where the model projects it), and a model
saved to JSON loads back the same, a malformed file being refused with a clear message."""

import json

import mujoco
import numpy as np
import pytest

from hardware.vision import CameraModel, CameraModelError, MarkerConfig, detect_marker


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
