# Two entry points for a fresh machine: `make run` (the main job) and `make test`.
# Each creates the local virtual environment .venv from pyproject.toml when needed, then compiles the Numba
# kernels into their cache (`make warm`: once per version of the sources, a second or two afterwards), so that
# no command stalls compiling later (a first `offboard sim` heartbeats within a second).
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out/demo

.PHONY: run test bench lint replicate warm clean

# The project alone flies the demo; the tests add the dev tools and Ray (the campaign's optional extra, which the
# suite exercises).
$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(BIN)/.installed-test: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,ray]'
	touch $@

warm: $(BIN)/.installed
	$(BIN)/python -m offboard.warm

run: warm
	$(BIN)/offboard demo --out $(OUT)

replicate: warm
	$(BIN)/offboard replicate --out out/replicate

test: warm $(BIN)/.installed-test
	$(BIN)/python -m pytest -q

bench: warm
	$(BIN)/python -m bench

lint: $(BIN)/.installed-test
	$(BIN)/ruff check offboard sim_bridge tests bench

clean:
	rm -rf $(VENV) out
