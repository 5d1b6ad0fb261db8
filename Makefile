# Two commands for a fresh machine: `make main` (the main job) and `make test`.
PYTHON ?= $(shell test -x /root/.pyenv/versions/3.12.1/bin/python3.12 && echo /root/.pyenv/versions/3.12.1/bin/python3.12 || command -v python3.12)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: main test test-slow validate benchmark venv

$(STAMP): pyproject.toml
	@test -n "$(PYTHON)" || { echo "error: Python 3.12 not found (looked for /root/.pyenv/versions/3.12.1/bin/python3.12 and python3.12 on PATH)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

main: $(STAMP)
	$(BIN)/ppl-imitation reproduce flagworld

validate: $(STAMP)
	$(BIN)/python -m validation.validate_posterior

benchmark: $(STAMP)
	$(BIN)/python -m benchmarks.bench_agents

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n 2

test-slow: $(STAMP)
	$(BIN)/python -m pytest -n 2 -m slow
