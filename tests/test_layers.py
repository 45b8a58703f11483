"""The layers of docs/architecture.md hold: importing every module of a layer, in a fresh
interpreter, loads nothing of the layers above it (nor the heavy libraries a layer promises
not to need), and the ``tdcr-twin`` command is the twin's commands plus the sim-to-real ones."""

import json
import subprocess
import sys

import pytest

IMPORT_ALL = """
import importlib, json, pkgutil, sys
package = importlib.import_module({package!r})
names = [package.__name__]
if hasattr(package, "__path__"):
    names += [m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")
              if not m.name.endswith("__main__")]
for name in names:
    importlib.import_module(name)
print(json.dumps({{"modules": names, "loaded": sorted({{m.split(".")[0] for m in sys.modules}})}}))
"""

LAYERS = [  # package, what it must not load
    ("tdcr_twin.pcc", {"mujoco", "dm_control", "torch", "hardware", "sim2real", "training"}),
    ("tdcr_twin.control", {"mujoco", "dm_control", "torch", "gymnasium", "hardware", "sim2real", "training"}),
    ("tdcr_twin", {"torch", "torchrl", "hardware", "sim2real", "training", "bench", "dynamixel_sdk", "cv2"}),
    ("hardware.ax12a", {"dynamixel_sdk", "serial", "mujoco"}),
    ("hardware.config", {"dynamixel_sdk", "serial", "mujoco"}),
    ("hardware", {"sim2real", "training", "bench", "torch"}),
    ("sim2real", {"training", "bench", "torch"}),
    ("training", {"hardware", "sim2real", "bench", "dynamixel_sdk", "cv2"}),
]


@pytest.mark.parametrize("package,forbidden", LAYERS, ids=[p for p, _ in LAYERS])
def test_a_layer_loads_nothing_of_the_layers_above_it(package, forbidden):
    out = subprocess.run([sys.executable, "-c", IMPORT_ALL.format(package=package)], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    found = json.loads(out.stdout.splitlines()[-1])
    assert len(found["modules"]) >= 1
    assert not forbidden & set(found["loaded"]), f"{package} loads {sorted(forbidden & set(found['loaded']))}"


def test_the_command_is_the_twins_commands_and_the_sim_to_real_ones():
    def commands(module):
        out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        return set(out.stdout.split("{", 1)[1].split("}", 1)[0].split(","))

    twin, full = commands("tdcr_twin.cli"), commands("sim2real.cli")
    assert {"statics", "twin-statics", "render", "track", "robot", "demo"} <= twin
    assert full - twin == {"validate-kinematics", "identify", "report"}
