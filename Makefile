# Batch sweeps of the acceleration capability of objects carried by cooperating arms.
# `make help` lists the targets.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-runtime
TSTAMP := $(VENV)/.installed-test
CONFIG ?= configs/paper.yaml
DATA   ?= data/paper
WORKERS ?= 2

.DEFAULT_GOAL := help
.PHONY: help env test lint sweep report validate bench clean

help:  ## list the targets
	@awk 'BEGIN{FS=":.*## "} /^[a-zA-Z_-]+:.*## /{printf "  %-10s %s\n", $$1, $$2}' $(MAKEFILE_LIST)

# Two stamps: the runtime (sweep, report, validate) and, on top of it, the test tools.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	@touch $(STAMP)

$(TSTAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(TSTAMP)

env: $(STAMP)  ## create .venv with the runtime dependencies only (what sweep/report/validate need)

test: lint  ## run ruff, then the test suite (adds the test tools to .venv if needed)
	$(PY) -m pytest -n 2 tests

lint: $(TSTAMP)  ## ruff check of the whole tree (rules in pyproject.toml)
	$(VENV)/bin/ruff check .

sweep: $(STAMP)  ## run the sweep of CONFIG (default configs/paper.yaml), then its report
	$(PY) -m pipeline sweep $(CONFIG) --workers $(WORKERS)
	$(PY) -m pipeline report data/$$($(PY) -c "import yaml,sys; print(yaml.safe_load(open('$(CONFIG)'))['name'])")

report: $(STAMP)  ## build the report of dataset DATA (default data/paper)
	$(PY) -m pipeline report $(DATA)

validate: $(STAMP)  ## check CONFIG and print how many cases it makes
	$(PY) -m pipeline validate $(CONFIG)

bench: $(TSTAMP)  ## run the benchmarks (needs the test tools: cvxpy); writes reports/bench/results.json and summary.md
	$(PY) bench/run.py

clean:  ## remove datasets, reports and caches (keeps .venv)
	rm -rf data/* reports/* .pytest_cache .hypothesis
	touch data/.gitkeep reports/.gitkeep
