# Two entry points on a fresh machine: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs
MUTATION_STAMP := $(VENV)/.installed-mutation

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test,bench,mujoco]'
	$(BIN)/ismc precompile
	touch $(STAMP)

# the docs tools on top of the test install (mkdocs, mkdocs-material, mkdocstrings[python])
$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,bench,docs]'
	touch $(DOCS_STAMP)

# cosmic-ray on top of the test install (the `mutation` extra)
$(MUTATION_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,bench,mujoco,mutation]'
	touch $(MUTATION_STAMP)

.PHONY: install demo test bench bench-full docs mutation
install: $(STAMP)

demo: $(STAMP)
	$(BIN)/ismc reproduce

# -n auto: one pytest-xdist worker per core; the session first compiles the standard kernels the
# cache lacks, in parallel (tests/conftest.py), so the workers load them instead of compiling.
# The real-time test (a 20-s drive against the wall clock) runs first, alone: beside a worker
# that compiles, a 50-ms deadline is missed for reasons that are not the drive's.
test: $(STAMP)
	$(BIN)/python -m pytest -q -m realtime
	$(BIN)/python -m pytest -q -n auto -m "not realtime"

# within 5 minutes: time to first result (cold and warm), then the run-time targets with fewer
# rounds; `make bench-full` is the full run-time benchmark (about 18 minutes)
bench: $(STAMP)
	$(BIN)/python benchmarks/bench_first_result.py
	$(BIN)/python benchmarks/bench_simulation.py --rounds 3 --batch-rounds 1 --startup-rounds 1 --target-rounds 9

bench-full: $(STAMP)
	$(BIN)/python benchmarks/bench_simulation.py

# The site into site/; --strict turns every warning (a broken link, an unresolvable reference,
# a docstring griffe cannot parse) into a failure. NO_MKDOCS_2_WARNING silences a banner of the
# Material theme about MkDocs 2, which is not a warning about this site.
docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

# Mutation testing of the core numerics on seeded random samples (docs/testing.md): the whole
# unmutated suite is mapped once (coverage and compiled calls per test; it also warms the
# caches), then each mutant runs the tests that run its line, from the warm caches minus what
# it makes stale. One mutant at a time, one thread. Not part of `make test`.
#   make mutation                                        # 120 mutants, seeds 20261216 then 20261224
#   make mutation MUTANTS=40 MUTATION_SEEDS=7 MUTATION_ARGS="--budget 300"
MUTANTS ?= 120
MUTATION_SEEDS ?= 20261216 20261224
MUTATION_ARGS ?=
mutation: $(MUTATION_STAMP)
	NUMBA_NUM_THREADS=1 $(BIN)/python mutation/run.py --sample $(MUTANTS) $(foreach s,$(MUTATION_SEEDS),--seed $(s)) $(MUTATION_ARGS)
