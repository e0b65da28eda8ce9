# Every target sets up .venv first if it is missing; CI calls `make test` (see .ci/run).
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# One BLAS/OpenMP thread: on this shared 2-core machine two threads stall whenever another
# process is busy (measured 15x slower batched numpy, 100x slower small torch updates).
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
export MPLBACKEND := Agg

.PHONY: run test bench lint format clean

$(PY):
	$(PYTHON) -m venv $(VENV)

# torch first, pinned: that pin takes the local CPU wheel; an unpinned torch pulls a CUDA build.
$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install torch==2.13.0
	$(PY) -m pip install -e '.[dev]'
	touch $(STAMP)

# Three PPO training seeds on the reference mix at once (one Ray worker each on the 2 cores),
# 4 M env steps each, then a residual PPO on the inverse-dynamics feedforward per seed, 1 M
# steps each: measured to fit, with the evaluation and the statistics, in 20 minutes here
# (README, Results).
run: $(STAMP)
	$(PY) train.py compare --out runs/compare --overwrite --train-seeds 0 1 2 --workers 3 \
		--total-timesteps 4000000 --residual ff-inverse-dynamics --residual-timesteps 1000000

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) benchmarks/bench.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

clean:
	rm -rf $(VENV) runs .pytest_cache
