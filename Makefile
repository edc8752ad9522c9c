# Two entry points for a fresh machine: `make run` (the main job) and `make test`.
# Each creates the local virtual environment .venv from pyproject.toml when needed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out/demo

.PHONY: run test bench lint replicate clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

run: $(BIN)/.installed
	$(BIN)/offboard demo --out $(OUT)

replicate: $(BIN)/.installed
	$(BIN)/offboard replicate --out out/replicate

test: $(BIN)/.installed
	$(BIN)/python -m pytest -q

bench: $(BIN)/.installed
	$(BIN)/python -m bench

lint: $(BIN)/.installed
	$(BIN)/ruff check offboard sim_bridge tests bench

clean:
	rm -rf $(VENV) out
