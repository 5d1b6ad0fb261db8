# Two commands for a fresh machine: `make main` (the main job) and `make test`.
# The Python that makes the venv: the first of PYTHON_TRIED that is 3.12 or newer (pyproject's
# requires-python), 3.12 (the tested one) first; or PYTHON=/path/to/python on the command line.
PYENV_PYTHONS = $(sort $(wildcard $(HOME)/.pyenv/versions/$(1)*/bin/python3))
PYTHON_TRIED := python3.12 $(call PYENV_PYTHONS,3.12) python3.13 python3.14 python3 \
	$(call PYENV_PYTHONS,3.1[3-9])
PYTHON ?= $(shell for p in $(PYTHON_TRIED); do \
	v=$$($$p -c 'import sys; print(sys.executable if sys.version_info >= (3, 12) else "")' \
	2>/dev/null) && test -n "$$v" && echo "$$v" && break; done)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LAB_STAMP := $(VENV)/.installed-lab

.PHONY: main test test-slow mutation validate benchmark venv docs lab strip tables

$(STAMP): pyproject.toml
	@test -n "$(PYTHON)" || { echo "error: no Python 3.12 or newer found (tried python3.12, \
	python3.13, python3.14 and python3 on PATH, and $(HOME)/.pyenv/versions/3.1[2-9]*/bin/python3); \
	install one, or name it: make PYTHON=/path/to/python3.12"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,docs]'
	touch $(STAMP)

# Jupyter and a `python3` kernel spec of the venv's Python, found first through JUPYTER_PATH
# (so a user's own `python3` kernel cannot shadow it).
$(LAB_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[lab]'
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 --display-name "Python 3 (ppl_imitation)"
	touch $(LAB_STAMP)

venv: $(STAMP)

main: $(STAMP)
	$(BIN)/ppl-imitation reproduce flagworld

validate: $(STAMP)
	$(BIN)/python -m validation.validate_posterior

# The speed figures: FlagWorld's agents one by one (bench_agents), then the paper's six
# experiments in one command from an empty compile cache (bench_paper; most of an hour here).
benchmark: $(STAMP)
	$(BIN)/python -m benchmarks.bench_agents
	$(BIN)/python -m benchmarks.bench_paper

# The result tables of README.md and docs/experiments.md, and docs/figures/NAME_summary.txt,
# from the shipped results (docs/results/NAME.nc, written by `ppl-imitation study`).
tables: $(STAMP)
	$(BIN)/python docs/results/generate.py

# The site (docs/ pages, API reference from the docstrings, notebooks as committed) in site/;
# strict: any warning fails the build.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

lab: $(LAB_STAMP)
	JUPYTER_PATH="$(abspath $(VENV))/share/jupyter" $(BIN)/jupyter lab $(if $(filter 0,$(shell id -u)),--allow-root) notebooks/README.md

# Strip outputs, execution counts and timings from every notebook (keeping the cell ids).
strip: $(STAMP)
	$(BIN)/nbstripout --keep-id notebooks/*.ipynb validation/*.ipynb

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(MAKE) --no-print-directory docs
	$(BIN)/python -m pytest -n 2 --dist worksteal

test-slow: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist worksteal -m slow
	$(MAKE) --no-print-directory mutation

# Mutation testing of findings.py (docs/testing.md; about 35 minutes with one child): fails when
# the tests kill fewer than 90% of the mutants. `make mutation MUTATION_CHILDREN=1` for one core.
MUTATION_CHILDREN ?= 2
mutation: $(STAMP)
	$(BIN)/python -m benchmarks.mutation --max-children $(MUTATION_CHILDREN)
