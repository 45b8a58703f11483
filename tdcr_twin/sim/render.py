"""Plots of arm shapes (matplotlib) and offscreen MP4 videos of the twin (MuJoCo + OpenCV)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np

from ..pcc.statics import StaticsResult
from ..plots import Figure
from ..robot import Robot

__all__ = ["plot_shapes"]


def plot_shapes(
    robot: Robot,
    shapes: Sequence[StaticsResult],
    labels: Sequence[str],
    path: str | Path,
    *,
    title: str | None = None,
    targets: np.ndarray | None = None,
) -> Path:
    """Save a PNG with a 3-D view and the xz and yz projections of each equilibrium shape.

    Disks are drawn as markers on the backbone; segment ends are larger. ``targets`` (n, 3)
    are drawn as a dotted path, e.g. a reference trajectory.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(16, 5.2), layout="constrained")
    grid = fig.add_gridspec(1, 4, width_ratios=[1.15, 0.08, 1, 1])
    ax3 = fig.add_subplot(grid[0, 0], projection="3d")
    axz = fig.add_subplot(grid[0, 2])
    ayz = fig.add_subplot(grid[0, 3])
    ends = np.cumsum([s.n_disks for s in robot.segments])
    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.9, max(len(shapes), 1)))
    for res, label, c in zip(shapes, labels, colors):
        p = res.disk_positions_m
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], "-o", color=c, ms=2.5, label=label)
        ax3.plot(*p[ends].T, "s", color=c, ms=5)
        axz.plot(p[:, 0], p[:, 2], "-o", color=c, ms=2.5, label=label)
        axz.plot(p[ends, 0], p[ends, 2], "s", color=c, ms=5)
        ayz.plot(p[:, 1], p[:, 2], "-o", color=c, ms=2.5, label=label)
        ayz.plot(p[ends, 1], p[ends, 2], "s", color=c, ms=5)
    if targets is not None:
        t = np.asarray(targets)
        ax3.plot(t[:, 0], t[:, 1], t[:, 2], ":", color="crimson", lw=1.2, label="reference path")
        axz.plot(t[:, 0], t[:, 2], ":", color="crimson", lw=1.2)
        ayz.plot(t[:, 1], t[:, 2], ":", color="crimson", lw=1.2)
    L = robot.total_length_m
    for ax, (h, v) in ((axz, ("x", "z")), (ayz, ("y", "z"))):
        ax.set_xlabel(f"{h} [m]")
        ax.set_ylabel(f"{v} [m]")
        ax.set_xlim(-0.8 * L, 0.8 * L)
        ax.set_ylim(-0.05 * L, 1.1 * L)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.axhline(0.0, color="k", lw=0.8)
    axz.set_title("xz plane (camera cam_xz)")
    ayz.set_title("yz plane (camera cam_yz)")
    ax3.set_xlim(-0.6 * L, 0.6 * L)
    ax3.set_ylim(-0.6 * L, 0.6 * L)
    ax3.set_zlim(0, 1.05 * L)
    ax3.set_box_aspect((1.0, 1.0, 1.0))
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize=7)
    fig.suptitle(title or f"{robot.name}: PCC equilibrium shapes")
    fig.savefig(path, dpi=110)
    return path


# --- offscreen video --------------------------------------------------------------------------
def _project(model, data, cam_id: int, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """World points (n, 3) -> pixel coordinates (n, 2) in a camera's image (row 0 at the top)."""
    pos = data.cam_xpos[cam_id]
    R = data.cam_xmat[cam_id].reshape(3, 3)  # columns: camera x, y, z axes in the world
    pc = (np.asarray(points) - pos) @ R  # camera coordinates; the camera looks along -z
    f = 0.5 * height / np.tan(0.5 * np.deg2rad(model.cam_fovy[cam_id]))
    depth = np.maximum(-pc[:, 2], 1e-9)
    return np.stack([0.5 * width + f * pc[:, 0] / depth, 0.5 * height - f * pc[:, 1] / depth], axis=1)


class FrameRenderer:
    """Offscreen RGB frames of a twin (built with ``scene=True``) from one of its cameras, with
    the caption (time, tip error), the reference path (red) and the tip trace (yellow) drawn
    in. Shadows and multisampling are off: on a software renderer they cost most of the
    time. Rendering is deterministic: the same states give the same frames."""

    def __init__(self, twin, *, camera: str = "cam_xz", width: int = 640, height: int = 480):
        import cv2
        import mujoco

        self._cv2 = cv2
        self.twin = twin
        self.model, self.data = twin.physics.model.ptr, twin.physics.data.ptr
        self.cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.cam_id < 0:
            cams = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(self.model.ncam)]
            raise ValueError(f"no camera {camera!r} in the model; cameras: {cams or 'none (build the Twin with scene=True)'}")
        self.camera = camera
        self.width, self.height = int(width), int(height)
        if self.model.vis.global_.offwidth < self.width or self.model.vis.global_.offheight < self.height:
            raise ValueError(f"{width}x{height} exceeds the model's offscreen buffer "
                             f"{self.model.vis.global_.offwidth}x{self.model.vis.global_.offheight}")
        self.renderer = mujoco.Renderer(self.model, self.height, self.width)
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = [1, 1, 1, 0, 0, 0]  # tip marker yes, tendon-hole sites no
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.trace: list[np.ndarray] = []

    def render(self, *, reference=None, target=None, caption: str = "") -> np.ndarray:
        """The current frame as an RGB array (height, width, 3), overlays drawn in.

        reference: (n, 3) path drawn in red; target: (3,) the reference point now, drawn as
        a red cross, with the tip's distance to it added to the caption.
        """
        cv2 = self._cv2
        self.twin.fresh_data()  # positions of the state just reached, not of the step before
        self.renderer.update_scene(self.data, camera=self.cam_id, scene_option=self.option)
        rgb = self.renderer.render()
        img = np.ascontiguousarray(rgb[:, :, ::-1])  # BGR for OpenCV
        tip = self.twin.tip_position()
        self.trace.append(tip)
        if reference is not None and len(reference) > 1:
            px = _project(self.model, self.data, self.cam_id, np.asarray(reference), self.width, self.height)
            cv2.polylines(img, [np.round(px).astype(np.int32)], False, (40, 40, 220), 1, cv2.LINE_AA)
        if len(self.trace) > 1:
            px = _project(self.model, self.data, self.cam_id, np.array(self.trace), self.width, self.height)
            cv2.polylines(img, [np.round(px).astype(np.int32)], False, (0, 200, 255), 2, cv2.LINE_AA)
        head = f"t = {self.twin.time_s:6.2f} s   camera {self.camera}"
        if target is not None:
            target = np.asarray(target, dtype=float)
            head += f"   tip error {np.linalg.norm(tip - target) * 1e3:6.1f} mm"
            (u, v), = np.round(_project(self.model, self.data, self.cam_id, target[None], self.width, self.height))
            cv2.drawMarker(img, (int(u), int(v)), (40, 40, 220), cv2.MARKER_CROSS, 14, 2)
        lines = [head] + [c for c in caption.split("\n") if c]
        for k, text in enumerate(lines):
            y = 22 + 20 * k
            cv2.putText(img, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 3, cv2.LINE_AA)
            cv2.putText(img, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (20, 20, 20), 1, cv2.LINE_AA)
        return img[:, :, ::-1]

    def close(self) -> None:
        self.renderer.close()


class VideoRecorder(FrameRenderer):
    """Frames of a ``FrameRenderer`` written to an MP4 (OpenCV, mp4v).

        with VideoRecorder(twin, "run.mp4", camera="cam_xz") as video:
            for ...:
                twin.step(...)
                video.frame(reference=path_xyz, target=path_xyz[k], caption="controller: MTJ")
    """

    def __init__(self, twin, path: str | Path, *, camera: str = "cam_xz", width: int = 640, height: int = 480,
                 fps: float = 30.0):
        super().__init__(twin, camera=camera, width=width, height=height)
        cv2 = self._cv2
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps),
                                      (self.width, self.height))
        if not self.writer.isOpened():
            self.renderer.close()
            raise RuntimeError(f"OpenCV cannot write {self.path} with the mp4v codec")
        self.frames = 0

    def frame(self, *, reference=None, target=None, caption: str = "") -> None:
        """Render the current state and append it to the video (arguments as ``render``)."""
        rgb = self.render(reference=reference, target=target, caption=caption)
        self.writer.write(np.ascontiguousarray(rgb[:, :, ::-1]))
        self.frames += 1

    def close(self) -> Path:
        self.writer.release()
        self.renderer.close()
        return self.path

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def tension_sweep_video(robot, path, *, seconds: float = 6.0, camera: str = "cam_iso", fps: float = 30.0,
                        tensions_n=None, width: int = 640, height: int = 480) -> dict:
    """An MP4 of the twin following a tension sweep: tendons pulled one after another (smooth
    ramps to 15 % of the working limit and back), or a constant ``tensions_n``.

    The frame rate is rounded so that a frame is a whole number of physics steps: video
    time is simulated time.
    """
    from .twin import Twin

    twin = Twin(robot, scene=True)
    n = robot.n_tendons
    wl = robot.tendons.working_limit_n
    steps_per_frame = max(1, int(round(1.0 / (fps * twin.timestep_s))))
    fps = 1.0 / (steps_per_frame * twin.timestep_s)
    n_frames = int(round(seconds * fps))
    with VideoRecorder(twin, path, camera=camera, fps=fps, width=width, height=height) as video:
        for k in range(n_frames):
            t = twin.time_s
            if tensions_n is None:
                phase = t / seconds * n
                i = min(int(phase), n - 1)
                T = np.zeros(n)
                T[i] = 0.15 * wl * np.sin(np.pi * (phase - i)) ** 2
            else:
                T = np.asarray(tensions_n, dtype=float)
            twin.set_tensions(T)
            twin.step(steps_per_frame)
            kind = "tension sweep" if tensions_n is None else "constant tensions"
            video.frame(caption=f"{kind}  T = [{', '.join(f'{x:.0f}' for x in T)}] N")
    return {"path": Path(path), "frames": video.frames, "fps": fps}
