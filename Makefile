# Two commands for a fresh machine: `make main` (the main job) and `make test`.
PYTHON ?= $(shell test -x /root/.pyenv/versions/3.12.1/bin/python3.12 && echo /root/.pyenv/versions/3.12.1/bin/python3.12 || command -v python3.12)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LAB_STAMP := $(VENV)/.installed-lab

.PHONY: main test test-slow validate benchmark venv docs lab strip

$(STAMP): pyproject.toml
	@test -n "$(PYTHON)" || { echo "error: Python 3.12 not found (looked for /root/.pyenv/versions/3.12.1/bin/python3.12 and python3.12 on PATH)"; exit 1; }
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

benchmark: $(STAMP)
	$(BIN)/python -m benchmarks.bench_agents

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
	$(MAKE) --no-print-directory docs
	$(BIN)/python -m pytest -n 2 --dist worksteal

test-slow: $(STAMP)
	$(BIN)/python -m pytest -n 2 --dist worksteal -m slow
