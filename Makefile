# fitrl — set-up is `make run` and `make test`; both create .venv on first use.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
CONFIG  ?= default
export WANDB_MODE ?= offline
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: install test test-all docs run quick bench physics clean

# the install's own output goes to stderr, so `make bench > out.json` stays JSON even on a fresh clone
$(STAMP): pyproject.toml
	@echo "installing $(VENV) (torch==2.13.0 CPU, then fitrl[dev,docs])" >&2
	@$(PY) -m venv $(VENV) >&2
	@$(BIN)/pip install --quiet --upgrade pip >&2
	@$(BIN)/pip install --quiet torch==2.13.0 >&2
	@$(BIN)/pip install --quiet -e ".[dev,docs]" >&2
	@touch $(STAMP)

install: $(STAMP)

# Test tiers. make test: the fast tier, to run after every change (every test not marked slow, the doctests
# included) over two pytest-xdist workers. make test-all: everything, the slow tests, the quick pipeline and
# the strict docs build included; CI runs it (.ci/run). --dist loadgroup runs each xdist_group on one worker
# (tests/conftest.py: a group per test file, one for the files that start Ray clusters or whole pipelines).
XDIST   ?= 2
PYTEST  := $(BIN)/python -m pytest -q -n $(XDIST) --dist loadgroup --durations=25

test: $(STAMP)
	$(PYTEST) -m "not slow"

test-all: $(STAMP)
	$(PYTEST)

# the API reference site (mkdocs.yml, docs/api/) into site/; --strict: a broken reference fails the build
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

run: $(STAMP)
	$(BIN)/fitrl run --config $(CONFIG)

physics: $(STAMP)
	$(BIN)/fitrl physics

bench: $(STAMP)  # stdout: the JSON summary only (@: no echo); BENCH_ARGS=--quick for a plumbing check
	@$(BIN)/python -m benchmarks.perf.run_all $(BENCH_ARGS)

clean:
	rm -rf $(VENV) .pytest_cache site
