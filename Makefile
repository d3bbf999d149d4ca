# rpr_singularity_control: set-up, tests and the main run in a local .venv.
# `make run` and `make test` set up .venv first if needed.

PYTHON ?= python3
VENV   := .venv
PY     := .venv/bin/python
STAMP  := $(VENV)/.installed

# Build tools used inside .venv (the editable install uses these, not an
# isolated build environment).
PIP_VERSION        := 26.3
SETUPTOOLS_VERSION := 84.2.1

.PHONY: install test run clean

install: $(STAMP)

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): requirements.txt setup.py setup.cfg package.xml | $(PY)
	$(PY) -m pip install --upgrade pip==$(PIP_VERSION) setuptools==$(SETUPTOOLS_VERSION)
	$(PY) -m pip install -r requirements.txt
	$(PY) -m pip install --no-build-isolation -e .
	touch $(STAMP)

# WORKERS=2 (the default): two pytest-xdist workers, each test module whole on one worker
# (--dist loadfile) so that its module-scoped ROS runs are made once; each worker has its own
# ROS domain ids (test/conftest.py). WORKERS=0: one test at a time, in this process.
WORKERS ?= 2
test: install
	$(PY) -m pytest -q $(if $(filter-out 0,$(WORKERS)),-n $(WORKERS) --dist loadfile) test

run: install
	$(VENV)/bin/rpr-run --scenario 5

# Bench-only dependencies (MuJoCo for bench/mujoco_ratio.py), not part of `make install`.
BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): requirements-bench.txt | $(STAMP)
	$(PY) -m pip install -r requirements-bench.txt
	touch $(BENCH_STAMP)

# `bench/` is a directory, so the target must be phony.
.PHONY: bench
bench: install $(BENCH_STAMP)
	$(PY) bench/run_all.py

clean:
	rm -rf $(VENV) build install log *.egg-info .pytest_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
