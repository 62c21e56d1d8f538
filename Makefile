# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
COSIM  := $(VENV)/bin/cosim
STAMP  := $(VENV)/.installed

.PHONY: run test fuzz fmus venv bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# Rebuilds only when the C sources change (content hash, see cosim/fmu/build.py).
fmus: $(STAMP)
	$(COSIM) build-fmus

# Loads the compiled cores once (cached in .numba-cache/, per version of the code: cosim/jit.py): a fresh clone compiles them
# here, ~20 s, not inside the first run's timed loop. Redone only when a Python source changed.
JIT := $(VENV)/.jit-warm
$(JIT): $(STAMP) $(shell find cosim observers -name '*.py')
	$(PY) -m cosim.run.warm_up
	touch $(JIT)

# The main job: the default scenario (a sprint across a wet patch), logged for Foxglove.
run: fmus $(JIT)
	$(COSIM) run wet-patch --out logs/demo.mcap

test: fmus $(JIT)
	$(PY) -m pytest -q

# Nightly-style robustness run (issue 12): >= 1000 hypothesis examples per fuzz test, a bigger signal
# matrix, 10000 rounds per FMU of the C fuzz under ASan/UBSan; prints the counts. COSIM_FUZZ=N scales.
COSIM_FUZZ ?= 1
fuzz: fmus $(JIT)
	COSIM_FUZZ=$(COSIM_FUZZ) $(PY) -m pytest -q -s -p no:cacheprovider tests/test_fuzz_cli.py \
		tests/test_signals.py tests/test_fmu_fuzz.py tests/test_fmu_faults.py

bench: fmus $(JIT)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf fmus/build .pytest_cache
