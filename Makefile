# The two commands of the README:  `make demo` (set-up + the main job, `snake traverse`)  and  `make test` (set-up + tests).
# Each makes its own virtual environment in .venv from this package's own files; nothing else is needed.
#   make demo    installs the runtime only: `pip install .` (ROS 2 wheels, PyBullet, numpy, matplotlib, ...)
#   make test    adds the test extra and what the tests need (the foxglove extra: foxglove_node's tests)
# Ray is an extra for those who ask: `make demo EXTRAS=ray`, `make test EXTRAS=ray` (its tests skip without it).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
EXTRAS ?=
comma  := ,
RUNTIME_STAMP := $(VENV)/.runtime
# The name helpers and CI know: the venv with the test extra.
STAMP  := $(VENV)/.installed
SOURCES := setup.py setup.cfg package.xml $(shell find snake_config snake_ros snake_sim_node snake_planner_node snake_msgs_json snake_cli snake_bag config resource launch models -type f -not -name '*.pyc' 2>/dev/null)

# The demo's ROS 2 graph stays on this machine unless the caller says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo test bench docs clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# `pip install .` also re-installs the package after a source change (the install is not editable).
$(RUNTIME_STAMP): $(SOURCES) | $(VENV)/bin/python
	$(PY) -m pip install --quiet '.$(if $(EXTRAS),[$(EXTRAS)])'
	touch $(RUNTIME_STAMP)

$(STAMP): $(SOURCES) | $(VENV)/bin/python
	$(PY) -m pip install --quiet '.[test,foxglove$(if $(EXTRAS),$(comma)$(EXTRAS))]'
	touch $(STAMP) $(RUNTIME_STAMP)

demo: $(RUNTIME_STAMP)
	$(VENV)/bin/snake traverse

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) bench/physics.py

docs: $(STAMP)
	$(PY) -m tools.docs
	SNAKE_RELIABILITY_DOC=docs/reliability.md $(PY) -m pytest --collect-only -q -p no:cacheprovider > /dev/null

clean:
	rm -rf $(VENV) build *.egg-info
