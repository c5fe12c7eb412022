# The two set-up commands are `make up` and `make test`; the rest are the small steps they use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
DATA_DIR ?= data

.PHONY: up test lint fmt install clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# Reinstall only when the project's requirements change.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet "torch==2.13.0"
	$(BIN)/pip install --quiet -e ".[sim,service,dev]"
	touch $(STAMP)

install: $(STAMP)

# Until the web app exists (issues 4-6), `make up` runs the core demo: generate fast-task demos,
# simulate progress labels, train PHIRL for a short budget and evaluate it.
up: install
	$(BIN)/phirl demo --out $(DATA_DIR)/demo

test: install
	$(BIN)/ruff check .
	$(BIN)/pytest

lint: install
	$(BIN)/ruff check .

fmt: install
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

clean-venv:
	rm -rf $(VENV)
