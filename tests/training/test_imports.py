"""Importing the training modules sets nothing: no environment variable (the scripts set their
thread variables only when run as scripts) and no import path; and the command line's modules
load neither NumPy nor torch, so that a bad command line is refused at once (torch takes
seconds to import)."""

import json
import os
import subprocess
import sys

from training.threads import THREAD_VARS

MODULES = ["training.train_ddpg", "training.config", "training.collectors", "training.evaluation",
           "training.run_folder", "training.interrupts", "training.sweep", "training.ship_policy",
           "training.study_table", "training.tune_baselines", "training.tune_compliance", "training.schedule_bound",
           "training.factories"]
LIGHT = MODULES[:8]  # train_ddpg.py's, the sweep's and ship_policy.py's: no NumPy, no torch

PROBE = """
import importlib, json, os, sys
env, path = dict(os.environ), list(sys.path)
for name in sys.argv[1:]:
    importlib.import_module(name)
heavy = [m for m in ("numpy", "torch", "torchrl", "mujoco") if m in sys.modules]
print(json.dumps({"env": {k: v for k, v in os.environ.items() if env.get(k) != v},
                  "path": [p for p in sys.path if p not in path], "heavy": heavy}))
"""


def probe(modules: list[str]) -> dict:
    """What importing ``modules`` in a fresh interpreter (no thread variables set) changed."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    out = subprocess.run([sys.executable, "-c", PROBE, *modules], env=env, capture_output=True, text=True, check=True,
                         cwd="/")
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_command_lines_modules_load_neither_numpy_nor_torch_and_set_nothing():
    got = probe(LIGHT)
    assert got == {"env": {}, "path": [], "heavy": []}


def test_no_training_module_sets_the_thread_variables_or_the_import_path():
    """(torch, Ray and pygame set variables of their own when they load, and Ray puts its
    vendored packages on the import path; not these.)"""
    got = probe(MODULES)
    assert not set(got["env"]) & {*THREAD_VARS, "PYTHONPATH"}, got["env"]
    assert [p for p in got["path"] if "site-packages" not in p] == [], got["path"]
