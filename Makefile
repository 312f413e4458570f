# `make` sets everything up on first use and then only redoes what changed:
# .venv from requirements.txt, the wheels' CMake fix, the colcon build of ros2_ws.
SHELL := bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := setup

PYTHON ?= python3.11
VENV := $(abspath .venv)
PY := $(VENV)/bin/python
WS := ros2_ws
# Every command that may start ROS processes runs through this wrapper.
WSRUN := tools/wsrun
PYTEST_ARGS ?=
# Two pytest-xdist workers, each a test file at a time (a module's fixtures stay in one process) and
# in its own block of ROS domains (tests/conftest.py); PYTEST_WORKERS=0 runs the suite in one process.
PYTEST_WORKERS ?= 2
PYTEST_PARALLEL := -n $(PYTEST_WORKERS) --dist loadfile

STAMP_REQUIREMENTS := $(VENV)/.stamp-requirements
STAMP_CMAKE_FIX := $(VENV)/.stamp-wheel-cmake-fix
# Inside install/ so that deleting the install tree triggers a rebuild.
STAMP_BUILD := $(WS)/install/.stamp-build
STAMP_GENERATED := $(VENV)/.stamp-generated-files-current
# numba's cache of the cores' compiled code (cbharl_framework/compiled.py) is made for the sources as they are.
STAMP_COMPILED := $(VENV)/.stamp-compiled-cores
CORE_SOURCES := $(shell find src -name '*.py' -type f)

# What colcon needs to redo. Python modules are not listed: with --symlink-install
# the package directories (and the config files) are symlinked, so edits need no rebuild.
BUILD_INPUTS := $(shell find src \( -name package.xml -o -name setup.py -o -name setup.cfg \
	-o -name CMakeLists.txt -o -name '*.msg' -o -name '*.srv' -o -path '*/resource/*' \
	-o -path '*/config/*' \) -type f)
# What the generated files (the .msg constant blocks, the params files, the settings tables of
# docs/*.md) are made from, and the pages themselves: an edit of one re-runs the checks that they
# are current, not colcon. (ExperimentConfig's module: experiment.py or an experiment package.)
GENERATOR_INPUTS := tools/gen_msg_constants.py tools/gen_params_yaml.py tools/make_wrong_cases.py tools/gen_settings_docs.py \
	tools/gen_graph_diagram.py src/cbharl_framework/cbharl_framework/ros/graph.py src/cbharl_agents/cbharl_agents/algorithms.py \
	src/cbharl_agents/cbharl_agents/protocol.py README.md \
	src/cbharl_sim/cbharl_sim/vocabulary.py src/cbharl_framework/cbharl_framework/settings.py src/cbharl_sim/cbharl_sim/config.py \
	src/cbharl_cbr/cbharl_cbr/retrieval.py src/cbharl_agents/cbharl_agents/agent.py src/cbharl_agents/cbharl_agents/learner.py \
	src/cbharl_bringup/cbharl_bringup/settings.py \
	$(wildcard src/cbharl_agents/cbharl_agents/experiment*.py src/cbharl_agents/cbharl_agents/experiment/*.py) \
	$(wildcard docs/*.md)

.PHONY: all setup build test test-unit test-graph run clean bench-sim experiment extensions ablations sensitivity soak

all: setup

setup: $(STAMP_BUILD) $(STAMP_COMPILED)

$(PY):
	@command -v $(PYTHON) >/dev/null || { echo "make: $(PYTHON) not found (the ROS 2 Jazzy wheels need CPython 3.11); set PYTHON=..." >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)

$(STAMP_REQUIREMENTS): requirements.txt | $(PY)
	$(PY) -m pip install --no-input -r requirements.txt
	touch $@

# pip (re)installs restore the broken paths, so the fix follows every install.
$(STAMP_CMAKE_FIX): $(STAMP_REQUIREMENTS) tools/fix_wheel_cmake.py
	$(PY) tools/fix_wheel_cmake.py
	touch $@

$(STAMP_GENERATED): $(STAMP_REQUIREMENTS) $(GENERATOR_INPUTS) $(BUILD_INPUTS)
	$(PY) tools/gen_msg_constants.py --check
	$(PY) tools/gen_params_yaml.py --check
	$(PY) tools/make_wrong_cases.py --check
	$(PY) tools/gen_settings_docs.py --check
	$(PY) tools/gen_graph_diagram.py --check
	touch $@

define colcon_build
	cd $(WS) && env CMAKE_PREFIX_PATH=$(VENV) AMENT_PREFIX_PATH=$(VENV) PATH="$(VENV)/bin:$$PATH" \
		$(VENV)/bin/colcon build --symlink-install --cmake-args -DPython3_EXECUTABLE=$(PY)
	touch $(STAMP_BUILD)
endef

# Order-only: the checks come first, but passing them is no reason to rebuild.
$(STAMP_BUILD): $(STAMP_CMAKE_FIX) $(BUILD_INPUTS) | $(STAMP_GENERATED)
	$(colcon_build)

# Compiled at setup, not by the first program that calls the cores (the experiment's loop takes ~16 s).
$(STAMP_COMPILED): $(STAMP_BUILD) $(CORE_SOURCES) tools/compile_cores.py
	$(WSRUN) $(PY) tools/compile_cores.py
	touch $@

# Always runs colcon, which takes ~5 s even with nothing to do (so `setup` skips it then).
build: $(STAMP_CMAKE_FIX) | $(STAMP_GENERATED)
	$(colcon_build)

# Both tiers (tests/conftest.py): unit (the pure core) and graph (ROS processes); then the count and the wall time.
test: setup
	@start=$$(date +%s); log=$$(mktemp); \
	set +e; $(WSRUN) $(PY) -m pytest $(PYTEST_PARALLEL) $(PYTEST_ARGS) 2>&1 | tee "$$log"; status=$${PIPESTATUS[0]}; set -e; \
	seconds=$$(( $$(date +%s) - start )); \
	counts=$$(tail -n 1 "$$log" | sed -E 's/^=+ //; s/ in [0-9.]+s.*$$//; s/ =+$$//'); rm -f "$$log"; \
	echo "make test: $$counts in $$(( seconds / 60 )) min $$(( seconds % 60 )) s"; \
	exit $$status

# One tier alone. The unit tier needs neither tools/wsrun nor the built workspace, only the venv.
test-unit: $(STAMP_REQUIREMENTS)
	$(PY) -m pytest -m unit $(PYTEST_PARALLEL) $(PYTEST_ARGS)

test-graph: setup
	$(WSRUN) $(PY) -m pytest -m graph $(PYTEST_PARALLEL) $(PYTEST_ARGS)

# The whole graph (simulator, retrieval service, two learners) with CB-HAQL in lockstep:
# results/cbhaql-seed1/ (per-trial CSV, Q-table checkpoints, learning curve, run.json); see docs/graph-and-launcher.md.
# By default every node runs in one process on the events executor, the fastest graph (docs/speed.md);
# RUN_GRAPH= make run starts a process per node, the launcher's default.
RUN_TRIALS ?= 1000
RUN_GRAPH ?= --compose --executor events
run: setup
	$(WSRUN) $(PY) -m cbharl_bringup.ros.launch --algorithm cbhaql --mode lockstep --trials $(RUN_TRIALS) --seed 1 $(RUN_GRAPH) --out results/cbhaql-seed1

# Long reliability checks, not part of `make test` (nor CI): the graph in realtime for
# SOAK_MINUTES (RSS growth, late ticks), then 20 learner kills; figures in docs/reliability.md.
SOAK_MINUTES ?= 10
soak: setup
	$(WSRUN) $(PY) tools/soak.py --minutes $(SOAK_MINUTES)

bench-sim: setup
	$(WSRUN) $(PY) tools/bench_sim.py

# The paper's experiment, default (paper) configuration: results/experiment-paper/ (see docs/learners-and-experiment.md).
experiment: setup
	$(WSRUN) cbharl-experiment

# The paper's future work: Q(lambda) and SARSA(lambda), plain, with the HAQL rule and with the case base, beside
# Q-learning, HAQL and CB-HAQL, by the paper's protocol: results/extensions/ (see docs/extensions.md). Prints its wall time.
extensions: setup
	$(WSRUN) $(PY) -m cbharl_agents.extensions

# The paper's two ambiguous readings as labelled variants beside the default (H once or at every
# decision; exploration as P(random) or as equation 2's exploitation threshold): results/ablations/.
ablations: setup
	$(WSRUN) $(PY) -m cbharl_agents.ablations

# The learning-rate question on the sweep path (a LocalCluster, one worker per CPU): alpha x H, every
# learner, the paper's protocol per cell; and the paper's 10,000-trial run at alpha 0.9 and 0.1:
# results/sensitivity/ (see docs/learners-and-experiment.md). Prints its wall time.
sensitivity: setup
	$(WSRUN) $(PY) -m cbharl_agents.sensitivity

# Keeps .venv (slow to remake); `rm -rf .venv` drops it too.
clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
