# The two set-up commands are `make up` and `make test`; the rest are the small steps they use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
DATA_DIR ?= data
PORT ?= 8000

.PHONY: up demo test lint fmt install clean-venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# Reinstall only when the project's requirements change.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet "torch==2.13.0"
	$(BIN)/pip install --quiet -e ".[sim,service,dev]"
	touch $(STAMP)

install: $(STAMP)

# `make up`: migrate the SQLite database under $(DATA_DIR), seed a small demo dataset with clips,
# a campaign and an annotator (printing the first admin's token and the annotator's sign-in link
# once), then serve the API and the browser app (URL printed) with one embedded worker for jobs
# (`phirl up`; the broker is a SQLite file under $(DATA_DIR)).
up: install
	PHIRL_DATA_DIR=$(DATA_DIR) $(BIN)/phirl db upgrade
	PHIRL_DATA_DIR=$(DATA_DIR) $(BIN)/phirl seed --url $${PHIRL_PUBLIC_URL:-http://127.0.0.1:$(PORT)}
	PHIRL_DATA_DIR=$(DATA_DIR) $(BIN)/phirl up --host 127.0.0.1 --port $(PORT)

# The core library's demo without the service: fast-task demos, simulated labels, PHIRL, evaluation.
demo: install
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
