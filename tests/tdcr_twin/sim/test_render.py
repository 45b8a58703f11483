"""Offscreen rendering: real frames from the rig's cameras, overlays, MP4 files, determinism."""

import cv2
import numpy as np
import pytest

from tdcr_twin.sim.render import VideoRecorder, _project, tension_sweep_video
from tdcr_twin.robot import preset
from tdcr_twin.tasks.trajectories import eq15_path
from tdcr_twin.sim.twin import Twin


@pytest.fixture(scope="module")
def stage():
    """The arm bent towards -y: towards cam_xz and cam_iso, and in cam_yz's image plane, so the
    marker on the tip disk's top face faces every camera."""
    twin = Twin(preset("default"), scene=True)
    twin.set_tensions([0, 8, 8, 0, 0, 0])
    twin.step(40)
    assert twin.tip_position()[1] < -0.05
    return twin


def read_video(path):
    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    return frames, fps


@pytest.mark.parametrize("camera", ["cam_xz", "cam_yz", "cam_iso"])
def test_projection_puts_the_tip_marker_where_it_is_drawn(stage, camera, tmp_path):
    """The yellow tip marker rendered by MuJoCo lies where _project puts it."""
    import mujoco

    with VideoRecorder(stage, tmp_path / "a.mp4", camera=camera) as video:
        rgb = video.render()
        marker = video.data.geom_xpos[mujoco.mj_name2id(video.model, mujoco.mjtObj.mjOBJ_GEOM, "tip_marker")]
        u, v = _project(video.model, video.data, video.cam_id, marker[None], 640, 480)[0]
    r, g, b = rgb[..., 0].astype(int), rgb[..., 1].astype(int), rgb[..., 2].astype(int)
    yellow = (r > 200) & (g > 160) & (b < 90)
    ys, xs = np.nonzero(yellow)  # the caption is black and white, the trace not drawn yet
    assert len(xs) > 10
    assert abs(xs.mean() - u) < 4 and abs(ys.mean() - v) < 4


@pytest.mark.parametrize("camera", ["cam_xz", "cam_yz", "cam_iso"])
def test_frames_show_the_arm_and_the_overlays(stage, camera, tmp_path):
    with VideoRecorder(stage, tmp_path / "b.mp4", camera=camera) as video:
        plain = video.render()
        path = eq15_path(np.linspace(0, 2 * np.pi, 200))
        drawn = video.render(reference=path, target=path[0], caption="controller: none")
    assert plain.shape == (480, 640, 3) and plain.dtype == np.uint8
    assert plain.std() > 10  # not a blank frame
    diff = np.abs(drawn.astype(int) - plain.astype(int)).sum(axis=2) > 60
    diff[:50, :] = False  # the caption band
    assert diff.sum() > 300  # the red path is drawn into the image
    red = (drawn[..., 0] > 180) & (drawn[..., 1] < 90) & (drawn[..., 2] < 90)
    assert red.sum() > 100


def test_mp4_has_every_frame_at_simulated_time(tmp_path):
    out = tension_sweep_video(preset("rao2021"), tmp_path / "sweep.mp4", seconds=1.0, camera="cam_yz")
    frames, fps = read_video(out["path"])
    assert len(frames) == out["frames"] == round(1.0 * out["fps"])
    assert fps == pytest.approx(out["fps"], rel=1e-3)
    assert frames[0].shape == (480, 640, 3)


def test_same_commands_same_frames(tmp_path):
    """Rendering is deterministic: two runs of the same sweep give identical raw frames."""
    def frames():
        twin = Twin(preset("default"), scene=True)
        out = []
        with VideoRecorder(twin, tmp_path / "d.mp4", camera="cam_iso") as video:
            for k in range(5):
                twin.set_tensions([3.0 * k, 0, 0, 0, 2.0 * k, 0])
                twin.step(4)
                out.append(video.render(caption=f"frame {k}"))
        return out

    a, b = frames(), frames()
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], a[-1])  # and the arm did move


def test_bad_camera_and_a_twin_without_scene_are_refused(tmp_path):
    with pytest.raises(ValueError, match="no camera 'nope'"):
        VideoRecorder(Twin(preset("default"), scene=True), tmp_path / "x.mp4", camera="nope")
    with pytest.raises(ValueError, match="scene=True"):
        VideoRecorder(Twin(preset("default")), tmp_path / "x.mp4", camera="cam_xz")
