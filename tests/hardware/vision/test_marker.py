"""hardware/vision/marker.py: on frames rendered from the twin with the lower part of the
marker ball hidden, the moments' centroid is pulled away from the ball's projection and the
fitted circle's centre is not."""

from hardware.vision import MarkerConfig, detect_marker
from tests.hardware.vision.scenes import VISIBLE_SHAPES, cover, shape


def test_centroid_of_the_half_hidden_ball_is_biased_and_the_circle_is_not(rig):
    twin, cams = rig
    shape(twin, VISIBLE_SHAPES[0])
    images = cams.render()
    model = cams.models()["cam_xz"]
    centre = cams.marker_position()
    truth = model.project(centre[None])[0]
    radius = float(twin.physics.model.ptr.geom_size[cams.marker_geom, 0])
    half = cover(images["cam_xz"], model, centre, radius, 0.45)  # the lower 45 % hidden
    moments = detect_marker(half, MarkerConfig(centre="moments"))
    circle = detect_marker(half, MarkerConfig(centre="circle"))
    assert abs(circle[1] - truth[1]) < 1.0 < truth[1] - moments[1]
    assert abs(circle[0] - truth[0]) < 0.5
