# Two entry points do all the set-up on a fresh machine:
#   make reproduce   -> reproduce the paper's experiments into results/
#   make test        -> run the test suite
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache
export MPLBACKEND ?= Agg
# One BLAS thread per process: our parallelism is processes (see hybridauv/cli/__init__.py).
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: reproduce test test-suite test-realtime test-slow bench clean cache-check

# Numba's cache does not notice edits in other files a kernel calls: drop it whenever any
# source file is newer than the cache's stamp.
cache-check:
	@if [ -d "$(NUMBA_CACHE_DIR)" ] && [ -n "$$(find hybridauv -name '*.py' -newer "$(NUMBA_CACHE_DIR)/.stamp" 2>/dev/null | head -n 1)$$([ -f "$(NUMBA_CACHE_DIR)/.stamp" ] || echo missing)" ]; then \
		echo "sources changed: clearing the numba cache"; rm -rf "$(NUMBA_CACHE_DIR)"; fi
	@mkdir -p "$(NUMBA_CACHE_DIR)" && touch "$(NUMBA_CACHE_DIR)/.stamp"

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

reproduce: $(STAMP) cache-check
	$(VENV)/bin/hybridauv reproduce --out results

# The law and form contract tests once more with the JIT off: the kernels' Python is checked too.
JIT_OFF_TESTS := tests/test_laws.py tests/test_forms.py tests/test_control_laws.py

# The kernels warmed up first (one process; it says what it compiles), then two steps at once
# (a sub-make with -j2, each step's output printed whole when it ends): the suite on
# TEST_WORKERS pytest-xdist workers at nice SUITE_NICE (the Numba cache is shared:
# core/kernels.py serialises its saves), and at normal priority the tests marked realtime
# (tests/conftest.py: real nodes on the wall clock, free ports, 2 s stops), which wait on the
# wall clock more than they compute: the scheduler gives them the CPU they ask for and the
# suite the rest, so their deadlines hold. Then the JIT-off step. Every test runs;
# docs/architecture.md, "Issue 20's targets: where they stand", the times.
TEST_WORKERS ?= 2
SUITE_NICE ?= 10
test: $(STAMP) cache-check
	$(PY) -c "from hybridauv.simulation.warmup import warmup; warmup(write=print)"
	@echo "the suite ($(TEST_WORKERS) workers, nice $(SUITE_NICE)) and the realtime tests at once; each one's output when it ends"
	$(MAKE) --no-print-directory -j2 --output-sync=target test-suite test-realtime
	NUMBA_DISABLE_JIT=1 $(PY) -m pytest -q -p no:cacheprovider $(JIT_OFF_TESTS) -k "not fourth_law"

# The two steps of `make test` that run at once (each can be run alone, after `make test` once).
test-suite: $(STAMP)
	nice -n $(SUITE_NICE) $(PY) -m pytest -q --durations=20 -n $(TEST_WORKERS) --dist worksteal -m "not slow and not realtime"

test-realtime: $(STAMP)
	$(PY) -m pytest -q --durations=10 -m "realtime and not slow"

# The full grids (the `slow` mark, pyproject.toml: every shipped vehicle's design checked over
# the full grid, the robustness study on 8 vehicles): .ci/run runs them after `make test`.
test-slow: $(STAMP) cache-check
	$(PY) -m pytest -q --durations=10 -n $(TEST_WORKERS) --dist worksteal -m slow

bench: $(STAMP) cache-check
	for b in benchmarks/*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .numba_cache results
