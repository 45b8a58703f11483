"""tasks/camera.py: the camera's tip is the true tip at the newest arrived frame's capture
time, interpolated between records, with its age; frame rate, jitter, losses and noise
as specified, seeded."""

import numpy as np
import pytest

from tdcr_twin.tasks.camera import Camera, CameraModel


def ramp(t):
    """A tip moving at (1, -2, 0.5) m/s from (0, 0, 0.4): linear, so interpolation is exact."""
    return np.array([t, -2.0 * t, 0.4 + 0.5 * t])


def film(model, *, dt=0.05, n=40, rng=None):
    cam = Camera(model, rng)
    out = []
    for k in range(n):
        t = k * dt
        cam.record(t, ramp(t))
        out.append((t, *cam.see(t)))
    return out


def test_the_ideal_camera_is_the_true_tip_of_the_same_period():
    for t, tip, age in film(CameraModel()):
        np.testing.assert_array_equal(tip, ramp(t))
        assert age == 0.0


@pytest.mark.parametrize("latency", [0.05, 0.1, 0.037, 0.125])
def test_latency_whole_or_fractional_shows_the_tip_that_much_earlier(latency):
    for t, tip, age in film(CameraModel(latency_s=latency)):
        if t < latency:  # no frame has arrived yet: the rest tip
            np.testing.assert_array_equal(tip, ramp(0.0))
            continue
        # frames at every record (50 ms): the newest captured at or before t - latency
        t_c = np.floor((t - latency) / 0.05 + 1e-9) * 0.05
        np.testing.assert_allclose(tip, ramp(t_c), atol=1e-12)
        assert age == pytest.approx(t - t_c)
        assert latency - 1e-9 <= age < latency + 0.05


def test_a_frame_rate_between_records_interpolates_the_tip():
    # 30 fps against 50 ms records, 40 ms latency: a frame captured between two records
    for t, tip, age in film(CameraModel(latency_s=0.04, fps=30.0)):
        if t < 0.04:
            continue
        t_c = np.floor((t - 0.04) * 30.0 + 1e-9) / 30.0
        np.testing.assert_allclose(tip, ramp(t_c), atol=1e-12)
        assert age == pytest.approx(t - t_c)


def test_jitter_drops_and_noise_are_seeded_and_frames_never_go_back():
    model = CameraModel(latency_s=0.05, jitter_s=0.06, fps=25.0, noise_m=1e-3, drop_rate=0.3)
    a = film(model, rng=np.random.default_rng(3), n=200)
    b = film(model, rng=np.random.default_rng(3), n=200)
    for (_, tip_a, age_a), (_, tip_b, age_b) in zip(a, b):
        np.testing.assert_array_equal(tip_a, tip_b)
        assert age_a == age_b
    c = film(model, rng=np.random.default_rng(4), n=200)
    assert any(not np.array_equal(x[1], y[1]) for x, y in zip(a, c))
    capture = [t - age for t, _, age in a]
    assert np.all(np.diff(capture) >= -1e-12)  # the newest frame shown never gets older
    ages = np.array([age for t, _, age in a[10:]])
    # at least the latency; at most latency + jitter + frames lost in a row (seen here: 30 % loss)
    assert ages.min() >= 0.05 - 1e-9 and ages.max() < 0.05 + 0.06 + 6 / 25.0
    assert ages.std() > 0.01  # jitter and losses make it vary
    # noise: the shown tip differs from the truth at its capture time by about noise_m
    err = np.array([tip - ramp(t - age) for t, tip, age in a[10:]])
    assert 0.5e-3 < err.std() < 1.5e-3


@pytest.mark.parametrize("kwargs, message", [
    ({"latency_s": -0.01}, "latency_s"), ({"jitter_s": float("nan")}, "jitter_s"), ({"fps": 0.0}, "fps"),
    ({"noise_m": -1.0}, "noise_m"), ({"drop_rate": 1.0}, "drop_rate"), ({"latency_s": "0.05"}, "latency_s"),
])
def test_bad_models_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CameraModel(**kwargs)


def test_a_random_camera_needs_a_generator_and_records_must_advance():
    with pytest.raises(ValueError, match="needs rng"):
        Camera(CameraModel(jitter_s=0.01))
    cam = Camera(CameraModel())
    with pytest.raises(RuntimeError, match="no tip yet"):
        cam.see(0.0)
    cam.record(0.0, ramp(0.0))
    with pytest.raises(ValueError, match="advance in time"):
        cam.record(0.0, ramp(0.0))
