# pps-bt: `make demo` runs the headless demo into runs/, `make test` runs the test suite.
# Both create (or reuse) .venv, install the system libraries for headless MuJoCo
# rendering when they are missing, and install the project with its dev extra.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: demo test lint bench sysdeps env clean

sysdeps:
	@bash scripts/install_sysdeps.sh

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	# torch first and pinned: the CPU build ships on this machine, a plain
	# requirement would pull a multi-GB CUDA build from the index.
	$(BIN)/pip install -q "torch==2.13.0"
	$(BIN)/pip install -q -e ".[dev]"
	touch $(STAMP)

env: sysdeps $(STAMP)

test: env
	$(BIN)/python -m pytest tests -q -n 2 --dist loadfile --durations=10

demo: env
	$(BIN)/pps-bt demo --out runs

lint: env
	$(BIN)/ruff check pps_bt tests
	$(BIN)/mypy pps_bt

clean:
	rm -rf $(VENV) runs .pytest_cache
