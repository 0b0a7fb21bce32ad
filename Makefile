# Orchard yield-mapping pipeline. `make yield-map` and `make test` work on a fresh Debian machine.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
ORCHARD := $(VENV)/bin/orchard
STAMP := $(VENV)/.installed
RUN ?= demo
STAGE ?=
DOWNSTREAM ?=
PYTEST_ARGS ?=

.PHONY: help setup setup-test yield-map stage status test bench clean train-detect

help:
	@echo "make yield-map [RUN=demo]        set up, run every stage, print the deliverables (reports/RUN/)"
	@echo "make stage STAGE=S [RUN=demo] [DOWNSTREAM=1]   rerun one stage (and what depends on it)"
	@echo "make status [RUN=demo]           freshness of every stage"
	@echo "make test                        set up (incl. GDAL/QGIS clients), check the import contracts, run the test suite"
	@echo "make bench                       run the benchmarks in bench/"
	@echo "make train-detect                retrain the committed apple detector (stages/detect/weights, ~40 min on 2 cores)"
	@echo "make clean RUN=name              delete a run's artifacts and reports"

$(STAMP): pyproject.toml scripts/system-deps.sh
	@bash scripts/system-deps.sh runtime
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -m pip install --quiet --disable-pip-version-check --upgrade pip
	@# the CPU build of torch first, so no dependency pulls a CUDA build
	@$(PY) -m pip install --quiet --disable-pip-version-check torch==2.13.0
	@$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	@# trackeval declares the GUI opencv-python; its metrics need only numpy/scipy
	@$(PY) -m pip install --quiet --disable-pip-version-check --no-deps trackeval==1.3.0
	@touch $@

setup: $(STAMP)

setup-test: setup
	@bash scripts/system-deps.sh test

yield-map: setup
	@$(ORCHARD) run $(RUN)

stage: setup
	@test -n "$(STAGE)" || { echo "usage: make stage STAGE=<stage> [RUN=$(RUN)] [DOWNSTREAM=1]"; exit 2; }
	@$(ORCHARD) run $(RUN) --only $(STAGE) --force $(if $(DOWNSTREAM),--downstream,)

status: setup
	@$(ORCHARD) status $(RUN)

test: setup-test
	@$(VENV)/bin/lint-imports
	@$(PY) -m pytest $(PYTEST_ARGS)

bench: setup
	@# as modules from the repository root, so bench/ imports the shared worlds as tests.worlds
	@set -e; for b in bench/*.py; do echo "== $$b"; $(PY) -m bench.$$(basename $$b .py); done

train-detect: setup
	@# the committed model (stages/detect/weights/MODEL_CARD.md): the real training split from ../shared/data and
	@# twin orchards 1002-1004 generated into build/detect-twin; one run of 16,000 steps (`--export-size` with no
	@# size: the network only), then the calibrated export
	@$(ORCHARD) train-detect --seed 0 --lr 2e-3 --steps 16000 --out build/detect-train --export-size
	@$(ORCHARD) train-detect --export-from build/detect-train/apple_det.pt
	@cp build/detect-train/apple_det.pt stages/detect/weights/apple_det.pt

clean:
	@test -n "$(RUN)" || { echo "usage: make clean RUN=<run>"; exit 2; }
	@$(ORCHARD) clean $(RUN)
