# tirecav: one-command setup. `make demo` runs the main job, `make test` the whole suite.
# Both bootstrap .venv from the pinned requirements on a machine with only python3.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.tirecav-stamp
OUT ?= out

# DDS must never discover or send beyond this machine; rclpy writes its logs under ROS_HOME.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_HOME := $(CURDIR)/.ros
export MPLBACKEND := Agg
# One BLAS thread per process: the suite and the DDS tests run several processes on two
# cores, where threaded OpenBLAS eigen-decompositions ran 4-8x slower from contention.
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export PYTHONDONTWRITEBYTECODE := 1

# Second guard for the DDS tests: a private network namespace with only loopback, where
# the machine allows it (root, as in CI). Falls back to the plain environment otherwise.
NETNS := $(shell unshare -n sh -c 'ip link set lo up' >/dev/null 2>&1 && echo yes)
ifeq ($(NETNS),yes)
ISOLATE = unshare -n sh -c 'ip link set lo up && exec "$$0" "$$@"'
else
ISOLATE =
endif

.PHONY: all venv demo test lint bench lock clean

all: test

$(STAMP): requirements.lock setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --use-pep517 -e .
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	@mkdir -p $(ROS_HOME) $(OUT)
	$(ISOLATE) $(PY) -m tirecav_ros.demo --out $(OUT)/demo

test: $(STAMP)
	@mkdir -p $(ROS_HOME)
	$(ISOLATE) $(PY) -m pytest -q --durations=15 test

lint: $(STAMP)
	$(PY) -m pytest -q test/test_flake8.py test/test_pep257.py

bench: $(STAMP)
	@mkdir -p $(ROS_HOME)
	for b in bench/bench_*.py; do $(ISOLATE) $(PY) $$b || exit 1; done

lock:
	$(PYTHON) -m venv /tmp/tirecav-lock-venv
	/tmp/tirecav-lock-venv/bin/pip install --quiet --dry-run --ignore-installed --report /tmp/tirecav-lock.json -r requirements.in
	$(PYTHON) .ci/lock.py /tmp/tirecav-lock.json requirements.lock

clean:
	rm -rf $(VENV) build install log $(OUT) .pytest_cache
