"""hardware/vision/__init__.py: the package hands on the names of capture, marker,
camera_model and stereo, and importing it (with calibration, the emulator's video and the rig)
loads no MuJoCo until ``from_mujoco`` runs."""


def test_the_vision_package_hands_on_its_names_and_loads_mujoco_only_when_asked():
    import subprocess
    import sys

    import hardware.vision as vision
    from hardware.vision import camera_model, capture, marker, stereo

    for module in (capture, marker, camera_model, stereo):
        for name in module.__all__:
            assert getattr(vision, name) is getattr(module, name), name
    assert set(vision.__all__) == {n for m in (capture, marker, camera_model, stereo) for n in m.__all__}
    # a camera model from a file, the tracker and the emulator's video need no MuJoCo until from_mujoco runs
    code = ("import sys, hardware.vision, hardware.vision.calibration, hardware.emulator.video, hardware.rig; "
            "sys.exit(int('mujoco' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
