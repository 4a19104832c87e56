# Targets create .venv and install the project on first use; later runs only re-install when
# pyproject.toml changes (the stamp file below), so `make test` is fast when nothing changed.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PORT   ?= 8501
# torch is pinned to the CPU build that lies on these machines' disk; a looser requirement would
# pull a multi-GB CUDA build.
TORCH  := torch==2.13.0
# robosuite for the `platforms` benchmark env, without its dependencies (see pyproject.toml:
# its mink==0.0.5 pin needs numpy<2); the ones it imports are listed in pyproject.toml.
ROBOSUITE := robosuite==1.5.2
export SDL_VIDEODRIVER ?= offscreen
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: help install sysdeps app test test-all bench results clean

help:
	@echo "make app    - start the study app on http://localhost:$(PORT) (PORT=NNNN to change)"
	@echo "make test   - install everything on first use, then run the default (fast) test suite"
	@echo "make test-all - also run the tests marked slow"
	@echo "make bench  - run the speed benchmarks in benchmarks/speed/ (BENCH=\"db report\" for some)"
	@echo "make results - rebuild every committed benchmark result from today's code (hours), then results/claims/"
	@echo "make clean  - remove .venv and caches"

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q $(TORCH)
	$(PY) -m pip install -q -e ".[dev]"
	$(PY) -m pip install -q --no-deps $(ROBOSUITE)
	@touch $(STAMP)

install: $(STAMP)

# System packages used by the tests: PostgreSQL (database suite) and Debian's Chromium (browser
# tests). Installed with apt-get when missing and we are root; otherwise a message says what to do.
sysdeps:
	@bash scripts/sysdeps.sh

app: $(STAMP)
	@PORT=$(PORT) bash scripts/run_app.sh

test: $(STAMP) sysdeps
	$(PY) -m pytest -n 2

test-all: $(STAMP) sysdeps
	$(PY) -m pytest -n 2 -m ""

bench: $(STAMP)
	$(PY) benchmarks/speed/run.py $(BENCH)

# Every committed result rerun with its own sidecar's arguments (study/benchmark/rebuild.py);
# `$(PY) -m study.benchmark.rebuild status` lists the stale ones first.
results: $(STAMP)
	$(PY) -m study.benchmark.rebuild rebuild --jobs 2

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
