"""The twin's shapes at which both tip cameras see the marker ball, the size of the frames
they render, and the helpers that settle the twin in a shape and hide part of the ball, for
the marker and stereo tests."""

import numpy as np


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


def shape(twin, tensions):
    twin.set_tensions(np.asarray(tensions, dtype=float))
    assert twin.settle().converged


def cover(image, model, centre_m, radius_m, fraction):
    """Paint the background over the lower ``fraction`` of the ball's image (something in front
    of it), returning a copy."""
    uv = model.project(centre_m[None])[0]
    r_px = model.K[1, 1] * radius_m / model.to_camera(centre_m[None])[0, 2]
    out = image.copy()
    top = int(round(uv[1] + r_px * (1 - 2 * fraction)))
    out[max(top, 0):int(uv[1] + r_px) + 3, int(uv[0] - r_px) - 3:int(uv[0] + r_px) + 4] = 0
    return out
