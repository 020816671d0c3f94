# Targets a newcomer can guess: `make demo`, `make test`. Everything installs into .venv from this repo's files.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
TORCH   := torch==2.13.0

.PHONY: setup test test-slow demo robustness docs lint format bench clean

setup: $(STAMP)

# torch first, from the pinned CPU wheel, so that pip never resolves a CUDA build for stable-baselines3
$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -e ".[plot,sb3,sbx,bench,dev,docs]"
	touch $(STAMP)

test: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy lathe_env agents bench train.py
	$(BIN)/lint-imports
	$(BIN)/pytest -q -n 2

# the slow oracle checks are cheap enough to run in `make test` too; this target runs them alone
test-slow: setup
	$(BIN)/pytest -q -m slow

# one BLAS/OpenMP thread: the shipped results were made so (the valve's dead band and play turn last-digit
# differences of a multi-threaded BLAS into different nanometre-level runs), and torch beside the simulation on
# 2 cores is about 7 x faster on one thread
demo robustness: export OMP_NUM_THREADS = 1
demo: setup
	$(BIN)/python train.py benchmark --version 2 --out results/v2
	$(BIN)/python train.py machinist --quick --out results/v2
	$(BIN)/python train.py benchmark --version 1 --out results/v1
	$(BIN)/python train.py rig-report --out results/v1
	$(BIN)/python train.py response --version 1 --out results/v1
	$(BIN)/python train.py benchmark --out results
	$(BIN)/python train.py lobes --out results
	$(BIN)/python train.py response --version 0 --out results
	$(BIN)/python train.py demo --out results

# the scores beyond the protocol (stability gain per start, plant errors, held-out grid): about 1 h with the shipped
# models (on v1, 805 s for passive, PID, LQG and three SAC models at one thread; 19 v1 models are shipped), so not
# part of `make demo`; writes results/robustness.md and results/v1/robustness.md
robustness: setup
	$(BIN)/python train.py robustness --version 1 --out results/v1
	$(BIN)/python train.py robustness --out results

# the site (mkdocs-material + mkdocstrings) into site/; --strict: any warning (a broken link, a docstring the
# parser misreads) fails the build
docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy lathe_env agents bench train.py
	$(BIN)/lint-imports

format: setup
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: setup
	$(BIN)/python bench/throughput.py
	$(BIN)/python bench/stability_map.py

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache .mypy_cache .ruff_cache
