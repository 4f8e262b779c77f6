# The two set-up commands of the README: `make demo` and `make test`.
# Both create .venv on first use and install the pinned versions of constraints.txt.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

SOURCES := $(wildcard course_lib graders tests benchmarks lectures solutions labs docs/*.py)

export MPLBACKEND := Agg
export PYTHONHASHSEED := 0

.PHONY: demo test test-second-cpu hub lint format clean site git-filter browser edition-check sandbox-tool student-jupyter

# `course autograde` runs each submission in bubblewrap: install it where we can (root with
# apt-get, as in CI), else say so and carry on (students never need it). Order-only: checking is
# instant and does not make the venv out of date.
sandbox-tool:
	@command -v bwrap >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    (apt-get update -qq && apt-get install -y -qq bubblewrap >/dev/null) \
	      || echo "warning: could not install bubblewrap; course autograde needs it"; \
	  else \
	    echo "note: bubblewrap (bwrap) is not installed; only course autograde needs it (as root: apt-get install bubblewrap)"; \
	  fi; }

$(STAMP): pyproject.toml constraints.txt | sandbox-tool
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found; install Python 3.11 or run 'make PYTHON=/path/to/python3.11 ...'"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	@$(MAKE) --no-print-directory git-filter
	@test -d solutions || $(MAKE) --no-print-directory student-jupyter
	touch $(STAMP)

# The student edition has no use for nbgrader's instructor controls (Validate button, Nbgrader
# menu, Create Assignment, formgrader): they are switched off in its own environment.
# The student-side assignment list (fetch, submit, fetch feedback through a hub's exchange) stays.
student-jupyter:
	for p in formgrader create-assignment course-list validate-assignment; do \
		$(BIN)/jupyter labextension disable --level=sys_prefix @jupyter/nbgrader:$$p >/dev/null 2>&1 || exit 1; \
	done
	for e in formgrader validate_assignment course_list; do \
		$(BIN)/jupyter server extension disable --sys-prefix nbgrader.server_extensions.$$e >/dev/null 2>&1 || exit 1; \
	done
	@echo "nbgrader's instructor controls are off in this student edition (the assignment list stays)"

# Notebook outputs never land in git: .gitattributes sends every .ipynb through nbstripout on
# `git add` (git runs the filter from the top of the work tree, so each work tree uses its own
# .venv). Outside a git clone (a student edition's archive) there is nothing to configure.
git-filter:
	@if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then \
		git config filter.nbstripout.clean '$(BIN)/python -m nbstripout --keep-id' && \
		git config filter.nbstripout.smudge cat && \
		git config filter.nbstripout.required true && \
		git config diff.ipynb.textconv '$(BIN)/python -m nbstripout --keep-id -t' && \
		echo "git: notebooks are stripped of their outputs on commit (nbstripout)"; \
	fi

# The browser tests drive Debian's Chromium (Playwright cannot download its own browser here).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
		if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
			echo "installing Debian's chromium for the browser tests..." && \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium >/dev/null; \
		else \
			echo "error: chromium not found; the browser tests need it (apt-get install chromium)"; exit 1; \
		fi; }

# `course hub` (docs/hub.md): configurable-http-proxy from the npm registry, inside the venv
# (git-ignored); it needs Node.js 20 or later.
HUB_NODE := $(VENV)/hub-node
CHP_VERSION := 5.3.0
hub: $(STAMP)
	@command -v npm >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm >/dev/null; \
	  else echo "error: npm not found; course hub needs Node.js 20+ (apt-get install nodejs npm)"; exit 1; fi; }
	@test -x $(HUB_NODE)/node_modules/.bin/configurable-http-proxy || \
	  npm install --prefix $(HUB_NODE) --no-audit --no-fund --no-save configurable-http-proxy@$(CHP_VERSION)

# The course website, offline, from the executed-lecture cache (course_output/site/index.html).
site: $(STAMP)
	$(BIN)/course site

demo: $(STAMP)
	$(BIN)/course demo

lint: $(STAMP)
	$(BIN)/ruff check $(SOURCES)
	$(BIN)/ruff format --check $(SOURCES)

# Two workers: notebooks and autograding runs spread over both cores.
test: lint browser $(if $(wildcard solutions),hub)
	$(BIN)/python -m pytest -n 2 --durations=25 -m "not second_path_only"

# The second CPU path (issue 24): the lectures' claims and the labs' gates again, with numpy and
# torch on their baseline SIMD kernels (no AVX2/FMA: another `exp`, `tanh` and matmul in the last
# bits) and BLAS on one thread. A claim or a grade that holds only on one path is a defect.
SECOND_CPU := ATEN_CPU_CAPABILITY=default NPY_DISABLE_CPU_FEATURES=X86_V3 OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1

test-second-cpu: $(STAMP) | sandbox-tool
	$(SECOND_CPU) $(BIN)/python -m pytest -n 2 -m cpu_paths --durations=10

format: $(STAMP)
	$(BIN)/ruff format $(SOURCES)
	$(BIN)/ruff check --fix $(SOURCES)

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache course_output

# The student edition, built into a fresh folder, must pass its own two README commands.
edition-check: $(STAMP)
	dir=$$(mktemp -d) && \
	$(BIN)/course release --student-edition $$dir/course --edition-only && \
	$(MAKE) -C $$dir/course demo test && \
	rm -rf $$dir
