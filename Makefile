# Two entry points for a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
SPEEDUP ?= 10
OUT    ?= runs

.PHONY: run test docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# the compiled kernels (fused map, C-space checks, roadmap search) are built once here, not by
# the first process that needs them
WARM_UP := @echo "coopnav: compiling the numba kernels once (about 20 s)" && \
	$(BIN)/python -c "import fusion.mapping.kernels, gcs.planner.planners; \
	fusion.mapping.kernels.warm_up(); gcs.planner.planners.warm_up()"
# coopnav's own modules compiled to bytecode before its processes start: where the environment
# says not to write bytecode (PYTHONDONTWRITEBYTECODE, as in many CI images), every process of a
# run would compile them again at its start; compileall writes only what changed
BYTECODE := @$(BIN)/python -m compileall -q -j 0 vehicles fusion gcs sitl > /dev/null
# how to reach the coopnav command once the target is done
AT_HAND := @echo "coopnav is in $(VENV)/bin: run '. $(VENV)/bin/activate' (or $(BIN)/coopnav ...)"

# setuptools' notes on editable installs (a UserWarning each) are not for a user of coopnav
PIP_INSTALL := PYTHONWARNINGS=ignore::UserWarning $(BIN)/python -m pip install --quiet

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(PIP_INSTALL) -e .
	$(WARM_UP)
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(PIP_INSTALL) -e '.[test]'
	$(WARM_UP)
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BYTECODE)
	$(BIN)/coopnav run --scenario paper --planner adp --speedup $(SPEEDUP) --out $(OUT)
	$(AT_HAND)

# The rooms' one-way imports (pyproject's [tool.importlinter]) first, then the suite in two
# worker processes, a test file each at a time (most tests wait on processes of their own, so
# two cores are better used; a file's module-wide runs are made once); pytest exits 5 when it
# collected no test: that is a failure too.
# ArduPilot's own SITL for the tests that fly it: $(COOPNAV_ARDUPILOT), else ../shared/ardupilot
# where it exists (those tests are skipped, saying so, without one)
COOPNAV_ARDUPILOT ?= $(if $(wildcard ../shared/ardupilot/bin/arducopter),$(abspath ../shared/ardupilot),)
export COOPNAV_ARDUPILOT

test: $(VENV)/.installed-test
	$(BYTECODE)
	$(BIN)/lint-imports --no-logo --no-cache
	$(BIN)/python -m pytest -n 2 --dist loadfile --durations=15 $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; \
	echo "coopnav is in $(VENV)/bin: run '. $(VENV)/bin/activate' (or $(BIN)/coopnav ...)"; \
	exit $$rc

# the mission outputs quoted in README.md and docs/, and their figures, from real runs
# (docs/regenerate.py); the benchmark tables keep the command, date and machine they came from
docs: $(VENV)/.installed
	$(BIN)/python docs/regenerate.py

clean:
	rm -rf $(VENV) runs .pytest_cache
