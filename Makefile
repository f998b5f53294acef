# Two commands do all the set-up on a fresh machine (see README.md):
#   make run    virtual environment, project installed, `overture serve` on 127.0.0.1:8000
#   make test   what the tests need (pip packages, Debian's chromium, PostgreSQL / Redis up), then lint and tests
PYTHON ?= python3
VENV   ?= .venv

.PHONY: run test lint bench venv

venv:
	PYTHON=$(PYTHON) VENV=$(VENV) bash scripts/setup.sh

run: venv
	$(VENV)/bin/overture serve

test:
	PYTHON=$(PYTHON) VENV=$(VENV) bash scripts/test.sh

lint:
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check . && \
	$(VENV)/bin/lint-imports && $(VENV)/bin/mypy engine service overture_client

bench:
	$(VENV)/bin/python bench/engine.py && $(VENV)/bin/python bench/render.py && \
	$(VENV)/bin/python bench/service.py && $(VENV)/bin/python bench/scale.py
