# The two set-up commands of the README: `make demo` and `make test`.
# Both create .venv on first use and install the pinned versions of constraints.txt.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

export MPLBACKEND := Agg
export PYTHONHASHSEED := 0

.PHONY: demo test lint format clean

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11 or run 'make PYTHON=/path/to/python3.11 ...'"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/course demo

lint: $(STAMP)
	$(BIN)/ruff check course_lib tests benchmarks lectures solutions labs
	$(BIN)/ruff format --check course_lib tests benchmarks lectures solutions labs

test: lint
	$(BIN)/python -m pytest

format: $(STAMP)
	$(BIN)/ruff format course_lib tests benchmarks lectures solutions labs
	$(BIN)/ruff check --fix course_lib tests benchmarks lectures solutions labs

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache course_output
