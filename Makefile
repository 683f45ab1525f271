# One command each: `make quickstart` (set up + run the main job), `make test`
# (set up + run the tests). Both create .venv with the CPU build of torch.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
TORCH ?= torch==2.13.0

.PHONY: setup quickstart test test-all bench clean

$(BIN)/otil: pyproject.toml
	$(PY) -m venv $(VENV)
	# torch first and pinned: an unpinned torch would pull a multi-GB CUDA build.
	$(BIN)/pip install -q "$(TORCH)"
	$(BIN)/pip install -q -e ".[test,plot,dmc,atari]"
	touch $(BIN)/otil

setup: $(BIN)/otil

quickstart: setup
	$(BIN)/otil rewards-demo

test: setup
	$(BIN)/python -m pytest

test-all: setup
	$(BIN)/python -m pytest -m "slow or not slow"

bench: setup
	$(BIN)/python benchmarks/rewarder.py

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info .pytest_cache
