"""Checkerboard calibration of a tip camera: intrinsics from several views, extrinsics in the
robot's base frame from one view of the board at a known pose.

    python -m hardware.calibrate cameras --camera /dev/video0 --board 9x6 --square-m 0.02 \\
        --board-pose board_pose.json --views 15 --out cam_xz.json
    python -m hardware.calibrate cameras --images shots/ --pose-image shots/pose.png ...

The board: ``cols x rows`` inner corners (OpenCV's pattern size), squares of ``square_m``.
Board frame: origin at the inner corner whose diagonal outer neighbour square is dark,
x along a row of corners (cols of them), y along a column (rows of them), z = x cross y;
corner (i, j) is at (i s, j s, 0). Use a board with cols + rows odd (9x6, 7x6): its two
ends look different, so its frame is defined without a 180 degree ambiguity.

The board-pose file (JSON) gives that frame in the base frame, p_base = R p_board + t:
``{"R": [[...], [...], [...]], "t_m": [x, y, z]}``.

Intrinsics: ``cv2.findChessboardCorners`` + ``cv2.cornerSubPix`` in each view, then
``cv2.calibrateCamera`` (K and the five distortion terms). Extrinsics: ``cv2.solvePnP`` of
the pose view with those intrinsics, chained with the board pose. Both RMS reprojection
errors are reported and each is refused above its bound.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .camera_model import CameraModel
from .capture import Camera, CameraConfig

__all__ = ["Board", "CalibrationError", "find_corners", "Intrinsics", "calibrate_intrinsics", "calibrate_extrinsics",
           "CalibrationResult", "calibrate", "load_board_pose", "main"]


class CalibrationError(RuntimeError):
    """Calibration could not be done or was not good enough; the message says why and what to do."""


@dataclass(frozen=True)
class Board:
    """A checkerboard: cols x rows inner corners, squares of square_m [m]."""

    cols: int
    rows: int
    square_m: float

    def __post_init__(self):
        for name in ("cols", "rows"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 3:
                raise ValueError(f"{name} (inner corners) must be an integer >= 3, got {v!r}")
        if not (self.square_m > 0 and np.isfinite(self.square_m)):
            raise ValueError(f"square_m must be a finite number > 0, got {self.square_m!r}")

    @classmethod
    def parse(cls, text: str, square_m: float) -> "Board":
        """'9x6' (inner corners) and a square size [m]."""
        try:
            cols, rows = (int(x) for x in str(text).lower().split("x"))
        except ValueError:
            raise ValueError(f"board must be COLSxROWS inner corners such as 9x6, got {text!r}") from None
        return cls(cols, rows, float(square_m))

    @property
    def pattern_size(self) -> tuple[int, int]:
        return self.cols, self.rows

    @property
    def unambiguous(self) -> bool:
        """True when the board's two ends differ (cols + rows odd), so a single view fixes its frame."""
        return (self.cols + self.rows) % 2 == 1

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) corner positions in the board frame [m], in OpenCV's corner order."""
        j, i = np.mgrid[0:self.rows, 0:self.cols]
        return np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], axis=1) * self.square_m


def _gray(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if img.ndim == 2:
        return img
    raise ValueError(f"expected a (h, w) or (h, w, 3) image, got shape {img.shape}")


def _orient(gray: np.ndarray, corners: np.ndarray, board: Board) -> np.ndarray:
    """Put corner 0 where the board frame's origin is (its diagonal outer square dark):
    sample the image at the centres of that square and of the opposite end's one through
    the board-to-image homography, and reverse the order if the far end is the dark one."""
    obj = board.object_points()[:, :2] / board.square_m
    H, _ = cv2.findHomography(obj, corners, 0)
    if H is None:
        return corners
    ends = np.array([[-0.5, -0.5], [board.cols - 0.5, board.rows - 0.5]])
    px = cv2.perspectiveTransform(ends.reshape(-1, 1, 2), H).reshape(-1, 2)
    h, w = gray.shape
    vals = []
    for u, v in px:
        ui, vi = int(round(u)), int(round(v))
        if not (1 <= ui < w - 1 and 1 <= vi < h - 1):
            return corners  # the end squares are outside the image: leave OpenCV's order
        vals.append(float(gray[vi - 1:vi + 2, ui - 1:ui + 2].mean()))
    return corners[::-1].copy() if vals[0] > vals[1] else corners


def find_corners(image: np.ndarray, board: Board) -> np.ndarray | None:
    """(cols * rows, 2) sub-pixel corner positions [px] in the board's order, or None when the
    whole board is not found in the image (BGR or gray)."""
    gray = _gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, board.pattern_size, flags=flags)
    if not found or corners is None:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria).reshape(-1, 2)
    if board.unambiguous:
        corners = _orient(gray, corners, board)
    return corners.astype(np.float64)


@dataclass(frozen=True)
class Intrinsics:
    """K (3, 3) [px], dist (5,) [-], rms_px: RMS reprojection error over all views [px],
    n_views, width, height [px]."""

    K: np.ndarray
    dist: np.ndarray
    rms_px: float
    n_views: int
    width: int
    height: int


def calibrate_intrinsics(images: Sequence[np.ndarray], board: Board, *, max_rms_px: float = 1.0,
                         min_views: int = 5, flags: int = 0) -> Intrinsics:
    """K and distortion from views (all of one size) of the board in varied poses.

    Views where the whole board is not found are skipped; fewer than ``min_views`` usable
    views, or an RMS reprojection error above ``max_rms_px`` [px], raise CalibrationError.
    ``flags``: cv2.calibrateCamera flags (e.g. cv2.CALIB_FIX_K3 for a mild lens).
    """
    if not images:
        raise CalibrationError("no calibration images given")
    size = _gray(images[0]).shape[::-1]
    obj, img = [], []
    for k, image in enumerate(images):
        g = _gray(image)
        if g.shape[::-1] != size:
            raise CalibrationError(f"view {k} is {g.shape[1]}x{g.shape[0]}, the first one {size[0]}x{size[1]}: "
                                   "calibrate one resolution at a time")
        c = find_corners(g, board)
        if c is not None:
            obj.append(board.object_points().astype(np.float32))
            img.append(c.astype(np.float32).reshape(-1, 1, 2))
    if len(img) < min_views:
        raise CalibrationError(f"the {board.cols}x{board.rows} board was found in {len(img)} of {len(images)} views, "
                               f"need {min_views}; check the --board size (inner corners), lighting and focus, and "
                               "keep the whole board in view")
    rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    if not rms <= max_rms_px:
        raise CalibrationError(f"intrinsic calibration RMS reprojection error {rms:.3f} px > {max_rms_px:g} px; "
                               "retake blurred views, check that the board is flat and its --square-m and size are "
                               "right")
    return Intrinsics(K=K, dist=np.asarray(dist, dtype=float).ravel()[:5], rms_px=float(rms), n_views=len(img),
                      width=int(size[0]), height=int(size[1]))


def calibrate_extrinsics(image: np.ndarray, board: Board, board_R, board_t_m, K, dist, *,
                         max_rms_px: float = 1.0) -> tuple[CameraModel, float]:
    """The camera model in the base frame from one view of the board at a known pose.

    board_R (3, 3), board_t_m (3,) [m]: the board frame in the base frame (p_base = R p_board
    + t). solvePnP gives p_cam = R_cb p_board + t_cb, so p_cam = R_cb R^T (p_base - t) + t_cb:
    R_cam = R_cb R^T, t_cam = t_cb - R_cam t. Returns (model, RMS reprojection error [px]).
    """
    if not board.unambiguous:
        raise CalibrationError(f"a {board.cols}x{board.rows} board looks the same turned half round: use one with "
                               "cols + rows odd (e.g. 9x6) for the extrinsics")
    corners = find_corners(image, board)
    if corners is None:
        raise CalibrationError("the board was not found in the pose view; keep it whole and sharp in the image")
    Rb = np.asarray(board_R, dtype=float)
    tb = np.asarray(board_t_m, dtype=float).reshape(3)
    K = np.asarray(K, dtype=float)
    dist = np.asarray(dist, dtype=float).ravel()
    obj = board.object_points()
    ok, rvec, tvec = cv2.solvePnP(obj, corners, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("solvePnP found no board pose in the pose view")
    rvec, tvec = cv2.solvePnPRefineLM(obj, corners, K, dist, rvec, tvec)
    reproj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((reproj.reshape(-1, 2) - corners) ** 2, axis=1))))
    if not rms <= max_rms_px:
        raise CalibrationError(f"extrinsic (pose view) RMS reprojection error {rms:.3f} px > {max_rms_px:g} px; "
                               "the intrinsics do not fit this view: recalibrate them at this resolution and focus")
    R_cb, _ = cv2.Rodrigues(rvec)
    R = R_cb @ Rb.T
    t = tvec.ravel() - R @ tb
    h, w = _gray(image).shape
    return CameraModel(K=K, dist=dist, R=R, t=t, width=w, height=h), rms


@dataclass(frozen=True)
class CalibrationResult:
    """model: the camera in the base frame; intrinsic_rms_px, extrinsic_rms_px [px]; n_views."""

    model: CameraModel
    intrinsic_rms_px: float
    extrinsic_rms_px: float
    n_views: int

    def info(self) -> dict:
        return {"intrinsic_rms_px": self.intrinsic_rms_px, "extrinsic_rms_px": self.extrinsic_rms_px,
                "n_views": self.n_views}


def calibrate(views: Sequence[np.ndarray], pose_view: np.ndarray, board: Board, board_R, board_t_m, *,
              max_rms_px: float = 1.0, flags: int = 0) -> CalibrationResult:
    """Intrinsics from ``views`` and the pose view together, then extrinsics from the pose view."""
    intr = calibrate_intrinsics(list(views) + [pose_view], board, max_rms_px=max_rms_px, flags=flags)
    model, rms = calibrate_extrinsics(pose_view, board, board_R, board_t_m, intr.K, intr.dist, max_rms_px=max_rms_px)
    return CalibrationResult(model=model, intrinsic_rms_px=intr.rms_px, extrinsic_rms_px=rms, n_views=intr.n_views)


def load_board_pose(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,) [m]) of the board frame in the base frame from a JSON file
    ``{"R": [[...]], "t_m": [...]}``; a malformed file raises ValueError naming it."""
    path = Path(path)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        R = np.array(d["R"], dtype=float)
        t = np.array(d["t_m"], dtype=float)
    except FileNotFoundError:
        raise ValueError(f"{path}: no such board-pose file") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: a board pose is JSON {{\"R\": 3x3 rotation, \"t_m\": [x, y, z]}} "
                         f"({exc!r})") from None
    if R.shape != (3, 3) or t.shape != (3,) or not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise ValueError(f"{path}: R must be 3x3 and t_m three finite numbers, got shapes {R.shape}, {t.shape}")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"{path}: R is not a rotation matrix (orthonormal, det +1)")
    return R, t


# --- command line ------------------------------------------------------------------------------
def _capture(camera: Camera, board: Board, n: int, *, min_gap_s: float = 1.0, out=sys.stderr) -> list[np.ndarray]:
    """n views in which the whole board is found, at least ``min_gap_s`` apart (move the board between them)."""
    views: list[np.ndarray] = []
    last = -np.inf
    while len(views) < n:
        frame = camera.read(2.0)
        if frame is None:
            raise CalibrationError(f"camera {camera.config.name} stopped sending frames ({camera.last_error})")
        if frame.t_s - last < min_gap_s or find_corners(frame.image, board) is None:
            continue
        views.append(frame.image)
        last = frame.t_s
        print(f"view {len(views)}/{n}: board found; move it to another pose (tilted, near, far, corners)", file=out)
    return views


def _read_image(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise CalibrationError(f"{path}: not an image OpenCV can read")
    return img


def main(argv: Sequence[str] | None = None) -> int:
    """Calibrate one camera with a checkerboard and write its CameraModel JSON."""
    ap = argparse.ArgumentParser(prog="python -m hardware.calibrate cameras", description=main.__doc__)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", help="device index, /dev/videoN or stream URL to capture from")
    src.add_argument("--images", type=Path, help="folder of saved views (png/jpg) instead of capturing")
    ap.add_argument("--pose-image", type=Path, help="with --images: the view of the board at --board-pose "
                    "(default: DIR/pose.png or DIR/pose.jpg)")
    ap.add_argument("--board", required=True, help="inner corners COLSxROWS, e.g. 9x6")
    ap.add_argument("--square-m", type=float, required=True, help="checker square side [m]")
    ap.add_argument("--board-pose", type=Path, required=True, help='JSON {"R": 3x3, "t_m": [x, y, z]}: the board '
                    "frame in the base frame for the pose view")
    ap.add_argument("--views", type=int, default=15, help="views to capture for the intrinsics")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--max-rms-px", type=float, default=1.0, help="refuse a calibration above this RMS error [px]")
    ap.add_argument("--save-views", type=Path, help="with --camera: also write the captured views here")
    ap.add_argument("--out", type=Path, required=True, help="camera model JSON to write")
    args = ap.parse_args(argv)
    try:
        board = Board.parse(args.board, args.square_m)
        board_R, board_t = load_board_pose(args.board_pose)
        if args.views < 1:
            raise ValueError(f"--views must be >= 1, got {args.views}")
    except ValueError as exc:
        ap.error(str(exc))
    try:
        if args.images is not None:
            files = sorted(p for p in args.images.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg", ".bmp"))
            pose = args.pose_image
            if pose is None:
                pose = next((p for p in files if p.stem == "pose"), None)
                if pose is None:
                    raise CalibrationError(f"{args.images}: no pose.png/pose.jpg; name the pose view with --pose-image")
            views = [_read_image(p) for p in files if p.resolve() != Path(pose).resolve()]
            pose_view = _read_image(Path(pose))
        else:
            cfg = CameraConfig(args.camera, width=args.width, height=args.height, fps=args.fps)
            with Camera(cfg) as cam:
                print(f"capturing {args.views} views of the {board.cols}x{board.rows} board from {cfg.name}",
                      file=sys.stderr)
                views = _capture(cam, board, args.views)
                input(f"place the board at the pose of {args.board_pose} and press Enter ")
                time.sleep(0.2)
                pose_view = None
                while pose_view is None:
                    frame = cam.read(2.0)
                    if frame is None:
                        raise CalibrationError(f"camera {cfg.name} stopped sending frames")
                    if find_corners(frame.image, board) is not None:
                        pose_view = frame.image
            if args.save_views is not None:
                args.save_views.mkdir(parents=True, exist_ok=True)
                for k, v in enumerate(views):
                    cv2.imwrite(str(args.save_views / f"view_{k:02d}.png"), v)
                cv2.imwrite(str(args.save_views / "pose.png"), pose_view)
        result = calibrate(views, pose_view, board, board_R, board_t, max_rms_px=args.max_rms_px)
    except Exception as exc:  # CalibrationError, CameraError: a clear message, no traceback
        if not isinstance(exc, (CalibrationError, RuntimeError, OSError)):
            raise
        print(f"calibration failed: {exc}", file=sys.stderr)
        return 1
    result.model.save(args.out, info=result.info())
    m = result.model
    print(f"wrote {args.out}: {m.width}x{m.height}, fx {m.K[0, 0]:.1f} fy {m.K[1, 1]:.1f} px, "
          f"cx {m.K[0, 2]:.1f} cy {m.K[1, 2]:.1f} px, camera at {np.round(m.centre_m, 4).tolist()} m; "
          f"RMS {result.intrinsic_rms_px:.3f} px ({result.n_views} views), pose view {result.extrinsic_rms_px:.3f} px")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
