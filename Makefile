# fitrl — set-up is `make run` and `make test`; both create .venv on first use.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
CONFIG  ?= default
export WANDB_MODE ?= offline
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test test-all run quick bench physics clean

# the install's own output goes to stderr, so `make bench > out.json` stays JSON even on a fresh clone
$(STAMP): pyproject.toml
	@echo "installing $(VENV) (torch==2.13.0 CPU, then fitrl[dev])" >&2
	@$(PY) -m venv $(VENV) >&2
	@$(BIN)/pip install --quiet --upgrade pip >&2
	@$(BIN)/pip install --quiet torch==2.13.0 >&2
	@$(BIN)/pip install --quiet -e ".[dev]" >&2
	@touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

test-all: $(STAMP)
	$(BIN)/python -m pytest -q

run: $(STAMP)
	$(BIN)/fitrl run --config $(CONFIG)

physics: $(STAMP)
	$(BIN)/fitrl physics

bench: $(STAMP)  # stdout: the JSON summary only (@: no echo); BENCH_ARGS=--quick for a plumbing check
	@$(BIN)/python -m benchmarks.perf.run_all $(BENCH_ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
