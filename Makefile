# Two commands for users: `make demo` (the wafer-stage study) and `make test`.
# Each creates its own virtual environment in .venv and installs what it needs.
PYTHON ?= python3
# the problems are small: one BLAS thread is faster than two on a loaded 2-core machine
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
VENV   ?= .venv
BIN     = $(VENV)/bin
OUT    ?= demo_out

.PHONY: demo test test-all lint bench docs clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-test: pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e ".[test,plot]"
	touch $@

$(VENV)/.installed-docs: pyproject.toml $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet -e ".[test,plot,docs]"
	touch $@

demo: $(VENV)/.installed-test
	$(BIN)/spatial-hinf demo --out $(OUT) --json

test: $(VENV)/.installed-test
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -m "not slow"

test-all: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/solvers.py
	$(BIN)/python benchmarks/identification.py
	$(BIN)/python benchmarks/feedforward.py

docs: $(VENV)/.installed-docs
	$(BIN)/python -m sphinx -W --keep-going -b html docs docs/_build/html

clean:
	rm -rf $(VENV) $(OUT) docs/_build docs/auto_tutorials .pytest_cache
