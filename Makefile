# Every target sets up .venv at the repo root on first use (Python 3.11), then runs.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
# The CPU wheel that this dev machine has on disk; on a GPU robot use e.g. TORCH_SPEC=torch (CUDA build).
TORCH_SPEC ?= torch==2.13.0
STAMP := $(VENV)/.installed

.PHONY: setup dry-run test test-slow test-all reliability reliability-long lint format typecheck bench clean-venv

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	@$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/python -m pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

setup: $(STAMP)

## The main job: mock world + runtime over Zenoh on loopback, driving to a goal.
dry-run: $(STAMP)
	$(BIN)/semnav dry-run

## The tests CI runs (everything not marked slow).
test: $(STAMP)
	$(BIN)/python -m pytest -m "not slow"

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

test-all: $(STAMP)
	$(BIN)/python -m pytest

## RELIABILITY.md's promises on real processes over Zenoh on loopback; prints the table (docs/RELIABILITY.md).
reliability: $(STAMP)
	$(BIN)/semnav soak

## The same with 10 minutes of driving under LiDAR floods and fuzz (issue 21).
reliability-long: $(STAMP)
	$(BIN)/semnav soak --minutes 10

lint: $(STAMP)
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format . && $(BIN)/ruff check --fix .

typecheck: $(STAMP)
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/semnav bench

clean-venv:
	rm -rf $(VENV)
