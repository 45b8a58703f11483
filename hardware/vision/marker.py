"""Segmentation of the tip marker (a coloured ball) in one BGR image: HSV threshold,
morphology, the largest blob of the right size, and its centre (image moments, or the circle
fitted to its outline when the tip disk hides part of the ball).

    uv = detect_marker(image_bgr, MarkerConfig())   # (u, v) [px] or None

Pixel convention (OpenCV's): pixel (u, v) = (column, row), the centre of the top-left pixel is
(0, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["MarkerConfig", "marker_mask", "detect_marker"]


@dataclass(frozen=True)
class MarkerConfig:
    """Segmentation of the tip marker (a coloured ball) in a BGR image.

    hsv_low, hsv_high: inclusive HSV bounds (OpenCV ranges: H 0-179, S and V 0-255). The
        defaults take the twin's yellow marker, rgba (1, 0.85, 0), H ~ 25, under any
        shading the rig's lights give, and nothing else in its scene.
    kernel_px: side of the elliptical kernel of the opening (removes specks) and closing
        (fills the specular highlight) [px]; 1 turns the morphology off.
    min_area_px, max_area_px: area bounds of the marker blob [px^2]; the largest blob within
        them is the marker.
    centre: how the centre is found. 'moments': centroid of the blob from its image
        moments. 'circle' (default): centre of the circle fitted (RANSAC, then least
        squares) to the blob's outline. The tip disk hides part of the ball from cameras
        that look up at it (the twin's: about half of it when the arm is straight); the
        centroid then sits on the visible part, 4-10 mm above the ball's centre, while the
        circle stays on the centre.
    circle_tol_px: distance of an outline point from the circle to count as on it [px].
    min_visible: with 'circle', the smallest fraction of the fitted disc the blob must
        cover [-]; a ball hidden more than that gives None (its visible sliver does not
        fix the centre), not a guess.
    """

    hsv_low: tuple[int, int, int] = (15, 100, 60)
    hsv_high: tuple[int, int, int] = (35, 255, 255)
    kernel_px: int = 3
    min_area_px: float = 12.0
    max_area_px: float = 40000.0
    centre: str = "circle"
    circle_tol_px: float = 1.0
    min_visible: float = 0.35

    def __post_init__(self):
        for name, top in (("hsv_low", (179, 255, 255)), ("hsv_high", (179, 255, 255))):
            v = getattr(self, name)
            if len(v) != 3 or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) for x in v):
                raise ValueError(f"{name} must be three integers (H, S, V), got {v!r}")
            if any(x < 0 or x > t for x, t in zip(v, top, strict=True)):
                raise ValueError(f"{name} {v} outside H 0-179, S 0-255, V 0-255")
            object.__setattr__(self, name, tuple(int(x) for x in v))
        if any(lo > hi for lo, hi in zip(self.hsv_low, self.hsv_high, strict=True)):
            raise ValueError(f"hsv_low {self.hsv_low} must not exceed hsv_high {self.hsv_high} in any channel")
        k = self.kernel_px
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"kernel_px must be an integer >= 1, got {k!r}")
        if not (0 < self.min_area_px < self.max_area_px and math.isfinite(self.max_area_px)):
            raise ValueError(f"need 0 < min_area_px < max_area_px (finite), got {self.min_area_px}, {self.max_area_px}")
        if self.centre not in ("moments", "circle"):
            raise ValueError(f"centre must be 'moments' or 'circle', got {self.centre!r}")
        if not (self.circle_tol_px > 0 and math.isfinite(self.circle_tol_px)):
            raise ValueError(f"circle_tol_px must be a finite number > 0, got {self.circle_tol_px!r}")
        if not (0 <= self.min_visible <= 1):
            raise ValueError(f"min_visible must be within [0, 1], got {self.min_visible!r}")


def marker_mask(image_bgr: np.ndarray, cfg: MarkerConfig) -> np.ndarray:
    """(h, w) uint8 mask (255 = marker colour) after the HSV threshold, opening and closing."""
    img = np.asarray(image_bgr)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"expected a (h, w, 3) uint8 BGR image, got {img.dtype} {img.shape}")
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, np.array(cfg.hsv_low, np.uint8), np.array(cfg.hsv_high, np.uint8))
    if cfg.kernel_px > 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (cfg.kernel_px, cfg.kernel_px))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    return mask


def _circle_lsq(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle through points (n, 2): algebraic (Kasa) fit, then Gauss-Newton on
    the geometric distances. Returns (centre (2,), radius)."""
    x, y = pts[:, 0], pts[:, 1]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:2] / 2
    r = math.sqrt(max(sol[2] + c @ c, 1e-12))
    for _ in range(5):
        d = pts - c
        dist = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        J = np.column_stack([-d[:, 0] / dist, -d[:, 1] / dist, -np.ones_like(dist)])
        res = dist - r
        step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c, r = c + step[:2], r + step[2]
        if np.abs(step).max() < 1e-6:
            break
    return c, float(r)


def _circle_through(p: np.ndarray) -> tuple[np.ndarray, float] | None:
    """Circle through three points (3, 2), None if they are (nearly) collinear."""
    (ax, ay), (bx, by), (cx, cy) = p
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-9:
        return None
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    centre = np.array([ux, uy])
    return centre, float(np.linalg.norm(p[0] - centre))


def _fit_circle(contour: np.ndarray, area: float, tol: float) -> tuple[np.ndarray, float] | None:
    """(centre (2,), radius) [px] of the circle that most outline points (n, 2) lie on, or None.

    RANSAC over point triples spread along the outline (a fixed-seed generator: the same
    image gives the same centre), then least squares on the inliers. The circle must hold at
    least the blob's area (a partly hidden ball shows less than its disc) and at most four
    times it, and its inliers must span more than half the circumference.
    """
    pts = contour.reshape(-1, 2).astype(float)
    n = len(pts)
    if n < 8:
        return None
    rng = np.random.default_rng(0)
    r_area = math.sqrt(area / math.pi)
    best, best_count = None, 0
    for _ in range(60):
        i = int(rng.integers(n))
        j = (i + int(rng.integers(n // 6, n // 2 + 1))) % n
        k = (j + int(rng.integers(n // 6, n // 2 + 1))) % n
        circ = _circle_through(pts[[i, j, k]])
        if circ is None:
            continue
        c, r = circ
        if not (0.9 * r_area <= r <= 2.0 * r_area):
            continue
        count = int(np.count_nonzero(np.abs(np.linalg.norm(pts - c, axis=1) - r) < tol))
        if count > best_count:
            best, best_count = (c, r), count
    if best is None:
        return None
    c, r = best
    for _ in range(2):
        inl = pts[np.abs(np.linalg.norm(pts - c, axis=1) - r) < tol]
        if len(inl) < 6:
            return None
        c, r = _circle_lsq(inl)
    # inliers must cover more than half the circle (a ball, not a patch of its outline)
    ang = np.arctan2(inl[:, 1] - c[1], inl[:, 0] - c[0])
    bins = np.unique(np.floor((ang + np.pi) / (2 * np.pi) * 24).astype(int) % 24)
    if len(bins) < 12 or not (0.9 * r_area <= r <= 2.0 * r_area):
        return None
    # the outline runs through the centres of the blob's boundary pixels, half a pixel inside
    return c, r + 0.5


def detect_marker(image_bgr: np.ndarray, cfg: MarkerConfig = MarkerConfig()) -> tuple[float, float] | None:
    """Pixel coordinates (u, v) of the marker centre in a BGR image (h, w, 3), or None.

    HSV threshold -> opening and closing -> outer contours -> the largest one whose area is
    within [min_area_px, max_area_px] -> its centre (``cfg.centre``: image-moments centroid,
    or the centre of the circle fitted to its outline). None when no blob qualifies or, with
    'circle', when no circle fits the outline or too little of the ball is visible.
    """
    mask = marker_mask(image_bgr, cfg)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    best, best_area = None, 0.0
    for cnt in contours:
        m = cv2.moments(cnt)
        area = m["m00"]
        # a contour's polygon area misses half a pixel all round: count the boundary too
        area_px = area + 0.5 * cv2.arcLength(cnt, True)
        if cfg.min_area_px <= area_px <= cfg.max_area_px and area_px > best_area:
            best, best_area = (cnt, m), area_px
    if best is None:
        return None
    cnt, m = best
    if m["m00"] <= 0:  # a one-pixel-wide blob: fall back to the mean of its pixels
        u, v = cnt.reshape(-1, 2).mean(axis=0)
        return float(u), float(v)
    if cfg.centre == "moments":
        return float(m["m10"] / m["m00"]), float(m["m01"] / m["m00"])
    fit = _fit_circle(cnt, best_area, cfg.circle_tol_px)
    if fit is None:
        return None
    c, r = fit
    if best_area < cfg.min_visible * math.pi * r * r:
        return None
    return float(c[0]), float(c[1])

