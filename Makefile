# vsagen: the two README commands are `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
MODELS := $(sort $(wildcard models/*.yaml))
# The installed package, afresh: setuptools' build/lib would carry modules that moved or were deleted.
REINSTALL := rm -rf build && $(BIN)/python -m pip install --quiet --no-deps --force-reinstall .

.PHONY: setup demo test regen check firmware clean bench

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet '.[test,mujoco]'
	touch $(STAMP)

setup: $(STAMP)

# Set up, then the main job on a shipped model: the planar VSA arm's layout and linearization,
# its C (generated/planar2_vsa/), every check, and its closed loop with plots (simulation/planar2_vsa/).
demo: $(STAMP)
	$(BIN)/vsagen info models/planar2_vsa.yaml
	$(BIN)/vsagen build models/planar2_vsa.yaml
	$(BIN)/vsagen check models/planar2_vsa.yaml
	$(BIN)/vsagen simulate models/planar2_vsa.yaml

# The installed (non-editable) package is what the tests run against.
test: $(STAMP)
	$(REINSTALL)
	$(BIN)/python -m pytest -q

# Rewrite generated/ from models/ (the committed golden output).
regen: $(STAMP)
	$(REINSTALL)
	for m in $(MODELS); do $(BIN)/vsagen build $$m || exit 1; done

check: $(STAMP)
	$(BIN)/vsagen check $(MODELS)

# Cortex-M4F (float) and Cortex-M7 (double) builds of every model under qemu: flash, RAM,
# stack per function, instructions per control call and the implied maximum rate.
# Needs gcc-arm-none-eabi, libnewlib-arm-none-eabi and qemu-system-arm (see .ci/run).
firmware: $(STAMP)
	$(REINSTALL)
	$(BIN)/vsagen firmware-report $(MODELS)

clean:
	rm -rf $(VENV) build *.egg-info

# Benchmarks against sympy, the straightforward CasADi script, Pinocchio (its release build and its
# algorithms on casadi::SX through CasADi's code generator) and SymForce (not part of `make test`):
# prints the tables and writes bench/results.md. Needs Eigen headers: apt-get install -y libeigen3-dev.
# The Pinocchio builds (about 10 minutes) are cached under bench/build/.
bench: $(STAMP)
	$(REINSTALL)
	$(BIN)/python -m pip install --quiet '.[bench]'
	$(BIN)/python bench/run.py
	$(BIN)/python bench/robustness.py
