# One entry point for set-up, demo, tests, the paper's table and the benchmarks.
# On a machine without apt ROS, every target first makes the project venv (.venv) with Jazzy
# from PyPI (requirements.txt, pinned). On a real Jazzy install, source /opt/ros/jazzy and use
# colcon directly; `make VENV=` with an empty VENV skips the venv.

PYTHON ?= python3
VENV ?= .venv
ifeq ($(strip $(VENV)),)
PY := python3
VENV_STAMP :=
else
PY := $(VENV)/bin/python
VENV_STAMP := $(VENV)/.installed
endif

# DDS on loopback and off domain 0; Fast DDS is the only RMW the wheels ship.
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
export PYTHONUNBUFFERED := 1
ROS_ENV = AMENT_PREFIX_PATH="$(abspath install/adaptive_rbf_control):$$($(PY) -c 'import sys; print(sys.prefix)'):$${AMENT_PREFIX_PATH:-}" PYTHONPATH="$(CURDIR):$${PYTHONPATH:-}"

SCENARIO ?= config/example1_f_g_unknown.yaml
QUICK ?=

.PHONY: all venv build demo test paper bench bench-compare lint clean

all: test

venv: $(VENV_STAMP)

$(VENV)/.installed: requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

build: venv
	$(ROS_ENV) $(PY) -m colcon build --base-paths . --build-base build --install-base install \
	    --event-handlers console_cohesion- summary- >/dev/null

demo: build
	mkdir -p runs/demo
	$(ROS_ENV) $(PY) -m adaptive_rbf_control.scenario $(SCENARIO) --record runs/demo/demo.mcap
	$(ROS_ENV) $(PY) -m adaptive_rbf_control.replay analyze runs/demo/demo.mcap
	$(ROS_ENV) $(PY) -m adaptive_rbf_control.replay plot runs/demo/demo.mcap --out runs/demo
	@echo "demo: recording runs/demo/demo.mcap, figures in runs/demo/"

test: build
	$(ROS_ENV) $(PY) -m pytest -q -rs

paper: venv
	$(ROS_ENV) $(PY) -m adaptive_rbf_control.paper --out runs/paper

bench: build
	$(ROS_ENV) $(PY) -m benchmarks.run $(if $(QUICK),--quick,) --write BENCHMARKS.md

# Before and after a change: BASE is another checkout, built (e.g. a git worktree of the
# revision before), its sections run in turns with this one's; the section goes to BENCHMARKS.md.
bench-compare: build
	@test -n "$(BASE)" || { echo 'usage: make bench-compare BASE=<other checkout>'; exit 2; }
	$(MAKE) -C $(BASE) build VENV=$(abspath $(VENV))
	$(ROS_ENV) $(PY) -m benchmarks.compare $(BASE) $(if $(QUICK),--quick,) --write BENCHMARKS.md

lint: venv
	$(ROS_ENV) $(PY) -m pytest -q test/test_flake8.py test/test_pep257.py

clean:
	rm -rf build install log runs .pytest_cache
