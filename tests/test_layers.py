"""The layers of docs/architecture.md hold: importing every module of a layer, in a fresh
interpreter, loads nothing of the layers above it (nor the heavy libraries a layer promises
not to need), no module names a layer above it in any import, at the top or inside a
function, and no module uses the private members of anything but itself (``self``, ``cls``)."""

import ast
import json
import subprocess
import sys
from pathlib import Path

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
    ("tdcr_twin.rig.ax12a", {"dynamixel_sdk", "serial", "mujoco"}),
    ("tdcr_twin.rig.config", {"dynamixel_sdk", "serial", "mujoco"}),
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



ROOT = Path(__file__).resolve().parents[1]
SUB = ("pcc", "sim", "control", "tasks", "rig", "validation", "envs", "cli", "demo")
NEVER = {  # module prefix -> the prefixes it must never import (its layers above, docs/architecture.md)
    "tdcr_twin": ("hardware", "sim2real", "training", "bench"),
    "tdcr_twin.robot": tuple(f"tdcr_twin.{s}" for s in SUB),
    "tdcr_twin.plots": tuple(f"tdcr_twin.{s}" for s in SUB),
    "tdcr_twin.pcc": tuple(f"tdcr_twin.{s}" for s in SUB if s != "pcc"),
    "tdcr_twin.sim": tuple(f"tdcr_twin.{s}" for s in ("control", "tasks", "rig", "validation", "envs", "cli", "demo")),
    "tdcr_twin.control": tuple(f"tdcr_twin.{s}" for s in ("sim", "tasks", "rig", "validation", "envs", "cli", "demo")),
    "tdcr_twin.validation": tuple(f"tdcr_twin.{s}" for s in ("control", "tasks", "rig", "envs", "cli", "demo")),
    "tdcr_twin.tasks": tuple(f"tdcr_twin.{s}" for s in ("rig", "validation", "envs", "cli", "demo")),
    "tdcr_twin.rig": tuple(f"tdcr_twin.{s}" for s in ("validation", "envs", "cli", "demo")),
    "tdcr_twin.envs": tuple(f"tdcr_twin.{s}" for s in ("validation", "cli", "demo")),
    "hardware": ("sim2real", "training", "bench"),
    "sim2real": ("training", "bench"),
    "training": ("hardware", "sim2real", "bench"),
}


def imported_modules(path: Path, module: str):
    """(line, module) of every import in the file, top-level or inside a function, with relative
    imports resolved against ``module`` (the file's dotted name)."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            if node.module is None:  # from . import x: the modules x
                yield from ((node.lineno, f"{target}.{a.name}") for a in node.names)
            else:
                yield node.lineno, target


def test_no_module_imports_a_layer_above_it_even_inside_a_function():
    broken = []
    for top in ("tdcr_twin", "hardware", "sim2real", "training"):
        for path in sorted((ROOT / top).rglob("*.py")):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            rules = [never for prefix, never in NEVER.items() if module == prefix or module.startswith(prefix + ".")]
            for line, target in imported_modules(path, module):
                for never in rules:
                    if any(target == n or target.startswith(n + ".") for n in never):
                        broken.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert broken == []


def test_the_static_check_sees_relative_and_lazy_imports(tmp_path):
    f = tmp_path / "mod.py"
    f.write_text("from ..sim.twin import Twin\n\ndef g():\n    from . import plants\n    import hardware.log\n")
    assert sorted(t for _, t in imported_modules(f, "tdcr_twin.tasks.mod")) == [
        "hardware.log", "tdcr_twin.sim.twin", "tdcr_twin.tasks.plants"]


# Private members (``x._name``) of anything but ``self`` or ``cls``: another object's, another
# module's, even another instance of the same class. A reach-around that the layout cannot
# show; a member another module needs gets a public name. The allowed ones, each with its reason:
PRIVATE_ALLOWED = {
    "torch._foreach_lerp_",  # training.factories: the target-network update TorchRL's own updaters use
    "server._handle",  # hardware.emulator.video: the request handler is a class inside its server's method
}


def foreign_private_members(path: Path):
    """(line, expression) of every ``x._name`` in the file whose ``x`` is not ``self`` or ``cls``."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
            yield node.lineno, ast.unparse(node)


def test_no_module_uses_another_objects_private_members():
    found = [f"{path.relative_to(ROOT)}:{line}: {expr}"
             for top in ("tdcr_twin", "hardware", "sim2real", "training", "bench")
             for path in sorted((ROOT / top).rglob("*.py"))
             for line, expr in foreign_private_members(path) if expr not in PRIVATE_ALLOWED]
    assert found == []


def test_the_private_member_check_sees_reads_and_writes(tmp_path):
    f = tmp_path / "mod.py"
    f.write_text("def g(twin, self):\n    twin._d.qpos[:] = 0\n    x = self._m\n    return twin.body._frames, y.__class__\n")
    assert sorted(e for _, e in foreign_private_members(f)) == ["twin._d", "twin.body._frames"]
