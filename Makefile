# The two set-up commands: `make demo` and `make test`. Each creates .venv if it is missing,
# installs the package into it, and runs with ROS discovery kept on this host.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?=

# ROS 2 discovery must never leave this machine (Fast DDS multicasts by default).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export MUJOCO_GL ?= egl
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: demo test install bench bench-floods lint golden readme clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: setup.py setup.cfg package.xml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[ros,test,sim]'
	touch $@

install: $(VENV)/.installed

demo: install
	$(BIN)/bcr-hop demo $(if $(OUT),--out $(OUT))

test: install
	$(BIN)/python -m pytest -q test

# The flood tests with their on-time claims asserted (>= 99 % of the ticks on time): run on a
# quiet machine; the suite itself checks that floods lose nothing and skip no tick.
bench-floods: install
	BCR_STRICT_TIMING=1 $(BIN)/python -m pytest -q -s test/test_reliability_node.py -k 'flood or ten_thousand or 10_khz'

bench: install
	$(BIN)/python benchmarks/bench_plan.py
	$(BIN)/python benchmarks/bench_ik.py
	$(BIN)/python benchmarks/bench_node.py

# Re-record the golden bag after an intended change of the node's outputs (test/data/golden/README.md).
golden: install
	rm -rf /tmp/bcr_golden
	$(BIN)/bcr-hop demo --out /tmp/bcr_golden --sequence "0.04,0,0;0.04,0.03,0.3" \
		--first-batch 1 --diagnostics-rate file --no-plots --quiet
	rm -rf test/data/golden/demo_bag && cp -r /tmp/bcr_golden/bag test/data/golden/demo_bag
	cp /tmp/bcr_golden/table.txt test/data/golden/table.txt

# Rewrite the README's measured rows from the commands they name (README.md is hand-written
# otherwise) and docs/parameters.md. `make readme SIM=1` also re-runs `bcr-hop sim --push
# --json` into docs/data/sim_push.json.
readme: install
	$(BIN)/python tools/build_readme.py $(if $(SIM),--sim)
	$(BIN)/python -m bcr_hop_planner.ros.params --markdown > docs/parameters.md

lint: install
	$(BIN)/ruff check bcr_hop_planner test benchmarks scripts tools

clean:
	rm -rf build install log *.egg-info .pytest_cache
