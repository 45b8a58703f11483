# tdcr-twin: two commands for a newcomer.
#   make demo   create .venv if needed, install, run the demo on the default robot
#   make test   create .venv if needed, install, run the test suite
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= runs/demo

# Rendering has no screen here: MuJoCo and dm_control use EGL (Mesa) offscreen.
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: demo test install lock bench results load-check clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -c constraints.txt pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,ray]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/tdcr-twin demo --out $(OUT)

test: $(STAMP)
	$(PY) -m pytest

# The real-time tests (hardware loop on the emulator, scale-out training) with one core held
# busy, REPEATS rounds, stopping at the first failure: make load-check [REPEATS=3]
REPEATS ?= 3
load-check: $(STAMP)
	PY=$(PY) bash bench/load_check.sh $(REPEATS)

# The benches run on one core: NumPy's BLAS pool is sized from these when it is imported.
ONE_CORE := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

bench: $(STAMP)
	$(ONE_CORE) $(PY) -m bench.timing.statics

# The generated blocks of README.md and docs/: the measured tables from the benches' saved tables
# (bench/results/, written by a bench run with --save, e.g.
# `OMP_NUM_THREADS=1 .venv/bin/python -m bench.studies.control --save`) and every command's --help.
results: $(STAMP)
	$(PY) -m bench.pages

# Re-resolve the dependencies of pyproject.toml into constraints.txt.
lock:
	rm -rf .lockvenv && $(PYTHON) -m venv .lockvenv
	.lockvenv/bin/pip install --quiet --upgrade pip && .lockvenv/bin/pip install --quiet -e '.[dev,ray]'
	{ echo '# Exact versions of every dependency, used as pip constraints by the Makefile.'; \
	  echo '# Regenerate after changing pyproject.toml: make lock'; \
	  .lockvenv/bin/pip freeze --all | grep -v -i -E '^(-e|tdcr|setuptools|wheel)' | sed -E 's/^torch==([0-9.]+)\+cpu$$/torch==\1/'; } > constraints.txt
	rm -rf .lockvenv

clean:
	rm -rf $(VENV) runs .pytest_cache
