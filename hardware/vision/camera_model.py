"""Camera models: base-frame points -> pixels, from a calibration file or a MuJoCo camera,
and two-view triangulation.

Pixel convention (OpenCV's): pixel (u, v) = (column, row), the centre of the top-left pixel is
(0, 0). A camera model maps a point p of the robot's base frame (origin at the base disk
centre, z along the undeflected backbone) into the camera frame (x right, y down, z forward)
as ``p_c = R p + t`` and then into the image through the pinhole ``K`` and OpenCV's
distortion (k1, k2, p1, p2, k3).

MuJoCo is imported only by ``CameraModel.from_mujoco``, when it is called.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

__all__ = ["CameraModelError", "CameraModel", "triangulate"]


class CameraModelError(ValueError):
    """A camera model (or its JSON file) is malformed; the message says which field and why."""



def _array(value, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CameraModelError(f"{name} must be numbers of shape {shape}, got {value!r}") from exc
    if a.shape != shape:
        raise CameraModelError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise CameraModelError(f"{name} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera: base-frame points -> pixels.

    K: (3, 3) intrinsic matrix [px] (fx, fy > 0, skew 0 or small, K[2] = (0, 0, 1)).
    dist: (5,) OpenCV distortion (k1, k2, p1, p2, k3) [-].
    R, t: (3, 3) rotation and (3,) translation [m] with p_camera = R p_base + t (camera
        frame: x right, y down, z along the optical axis).
    width, height: the image size the model holds for [px].
    """

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    FORMAT = "tdcr-twin camera model 1"

    def __post_init__(self):
        K = _array(self.K, (3, 3), "K")
        dist = _array(self.dist, (5,), "dist")
        R = _array(self.R, (3, 3), "R")
        t = _array(self.t, (3,), "t")
        if not (K[0, 0] > 0 and K[1, 1] > 0) or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0 or K[2, :2].any():
            raise CameraModelError(f"K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, got {K.tolist()}")
        err = np.abs(R @ R.T - np.eye(3)).max()
        if err > 1e-6 or np.linalg.det(R) < 0:
            raise CameraModelError(f"R must be a rotation matrix (orthonormal, det +1); |R R^T - I| = {err:.2g}, "
                                   f"det = {np.linalg.det(R):.4g}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise CameraModelError(f"{name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name, a in (("K", K), ("dist", dist), ("R", R), ("t", t)):
            object.__setattr__(self, name, a)

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix K [R | t] (distortion not included)."""
        return self.K @ np.column_stack([self.R, self.t])

    @property
    def centre_m(self) -> np.ndarray:
        """(3,) the camera's optical centre in the base frame [m]: -R^T t."""
        return -self.R.T @ self.t

    def to_camera(self, points_m) -> np.ndarray:
        """(n, 3) base-frame points [m] -> (n, 3) camera-frame points [m]."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 3)
        return p @ self.R.T + self.t

    def project(self, points_m) -> np.ndarray:
        """(n, 3) base-frame points [m] -> (n, 2) pixel coordinates (u, v), distortion included."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 3)
        if len(p) == 0:
            return np.zeros((0, 2))
        rvec, _ = cv2.Rodrigues(self.R)
        uv, _ = cv2.projectPoints(p, rvec, self.t, self.K, self.dist)
        return uv.reshape(-1, 2)

    def undistort(self, uv) -> np.ndarray:
        """(n, 2) measured pixels -> (n, 2) pixels of the ideal pinhole K (distortion removed)."""
        pts = np.asarray(uv, dtype=float).reshape(-1, 1, 2)
        if not self.dist.any():
            return pts.reshape(-1, 2).copy()
        return cv2.undistortPoints(pts, self.K, self.dist, P=self.K).reshape(-1, 2)

    # --- files ---------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {"format": self.FORMAT, "width": self.width, "height": self.height, "K": self.K.tolist(),
                "dist": self.dist.tolist(), "R": self.R.tolist(), "t": self.t.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        if not isinstance(d, dict):
            raise CameraModelError(f"a camera model is a JSON object, got {type(d).__name__}")
        if d.get("format") != cls.FORMAT:
            raise CameraModelError(f"'format' must be {cls.FORMAT!r}, got {d.get('format')!r}")
        need = ("K", "dist", "R", "t", "width", "height")
        missing = [k for k in need if k not in d]
        if missing:
            raise CameraModelError(f"missing field(s) {missing}; a camera model has {list(need)}")
        return cls(K=d["K"], dist=d["dist"], R=d["R"], t=d["t"], width=d["width"], height=d["height"])

    def save(self, path: str | Path, *, info: dict | None = None) -> Path:
        """Write the model as JSON; ``info`` (e.g. the calibration's RMS error) is stored
        alongside and ignored by ``load``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        d = self.to_dict()
        if info:
            d["info"] = info
        path.write_text(json.dumps(d, indent=2) + "\n", encoding="utf-8")
        return path

    @classmethod
    def load(cls, path: str | Path) -> "CameraModel":
        """Read a model written by ``save``; a malformed file raises CameraModelError naming it."""
        path = Path(path)
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise CameraModelError(f"{path}: no such camera model file") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CameraModelError(f"{path}: not valid JSON ({exc})") from exc
        try:
            return cls.from_dict(d)
        except CameraModelError as exc:
            raise CameraModelError(f"{path}: {exc}") from None

    # --- MuJoCo -------------------------------------------------------------------------
    @classmethod
    def from_mujoco(cls, model, data, camera_name: str, width: int, height: int) -> "CameraModel":
        """The exact pinhole model of a MuJoCo camera rendered at width x height [px].

        MuJoCo's camera looks along its -z axis with y up (columns of ``data.cam_xmat``);
        OpenCV's along +z with y down, so R = diag(1, -1, -1) cam_xmat^T and
        t = -R cam_xpos. Square pixels, f = (height / 2) / tan(fovy / 2), principal point
        at the image centre ((width - 1) / 2, (height - 1) / 2 in OpenCV's pixel-centre
        convention), no distortion. Uses the camera pose in ``data`` (run mj_forward or
        mj_kinematics after moving it); the world frame is taken as the base frame.
        """
        import mujoco

        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name)
        if cid < 0:
            cams = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"no camera {camera_name!r} in the model; cameras: {cams or 'none'}")
        if int(model.cam_projection[cid]) != int(mujoco.mjtProjection.mjPROJ_PERSPECTIVE):
            raise ValueError(f"camera {camera_name!r} is orthographic: no pinhole model")
        if np.any(model.cam_sensorsize[cid] > 0):
            raise ValueError(f"camera {camera_name!r} is defined by sensorsize/focal: only fovy cameras are "
                             "supported")
        width, height = int(width), int(height)
        if width < 1 or height < 1:
            raise ValueError(f"width and height must be >= 1, got {width}x{height}")
        f = 0.5 * height / math.tan(0.5 * math.radians(float(model.cam_fovy[cid])))
        K = np.array([[f, 0.0, 0.5 * (width - 1)], [0.0, f, 0.5 * (height - 1)], [0.0, 0.0, 1.0]])
        xmat = np.asarray(data.cam_xmat[cid], dtype=float).reshape(3, 3)
        R = np.diag([1.0, -1.0, -1.0]) @ xmat.T
        # re-orthonormalize (cam_xmat is float64 but may carry 1e-16 noise)
        u, _, vt = np.linalg.svd(R)
        R = u @ vt
        t = -R @ np.asarray(data.cam_xpos[cid], dtype=float)
        return cls(K=K, dist=np.zeros(5), R=R, t=t, width=width, height=height)


# --- triangulation --------------------------------------------------------------------------
def triangulate(models: Sequence[CameraModel], uvs) -> tuple[np.ndarray, np.ndarray]:
    """The base-frame point [m] seen at pixel uvs[i] by camera models[i], two cameras.

    The pixels are undistorted into each camera's ideal pinhole, triangulated linearly with
    ``cv2.triangulatePoints(P_0, P_1, ...)`` (DLT) and the result reprojected through each
    full model. Returns (xyz (3,) [m], reprojection_px (2,): distance between the measured
    and reprojected pixel in each view [px]).
    """
    if len(models) != 2:
        raise ValueError(f"triangulate takes two camera models, got {len(models)}")
    uv = np.asarray(uvs, dtype=float)
    if uv.shape != (2, 2) or not np.all(np.isfinite(uv)):
        raise ValueError(f"uvs must be two finite pixel pairs, shape (2, 2), got {uv.shape}")
    und = [m.undistort(uv[i:i + 1]) for i, m in enumerate(models)]
    X = cv2.triangulatePoints(models[0].P, models[1].P, und[0].T, und[1].T)[:, 0]
    if abs(X[3]) < 1e-12:
        xyz = np.full(3, np.nan)
        return xyz, np.full(2, np.inf)
    xyz = X[:3] / X[3]
    reproj = np.array([float(np.linalg.norm(m.project(xyz[None])[0] - uv[i])) for i, m in enumerate(models)])
    return xyz, reproj

