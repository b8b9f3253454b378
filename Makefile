# manipctl: the two commands of the quick start, plus benchmarks.
#   make demo   creates .venv, installs manipctl with the URDF and MuJoCo extras, runs `manipctl reproduce`
#   make test   ruff + the whole pytest suite (installs first)
#   make test-fast  ruff + the suite without the tests marked slow (the inner loop)
#   make warmup the kernels compiled ahead of time (manipctl warmup --all)
#   make bench  speed against baselines measured in the same run
#   make bench-peers  Drake (drake==1.51.1) in a venv of its own, build/drake-venv, for make bench's
#               work-precision against Drake (never built by make test)
#   make dist   sdist and wheel into dist/
#   make docs   the documentation site into docs/_build/html (the gallery run; warnings are errors)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# make demo needs only the URDF and MuJoCo extras (the Panda, UR5 and FR3 scenarios; panda-collision-pulse runs in MuJoCo); make test, bench,
# docs and dist install every extra (which also satisfies the demo)
DEMO_STAMP := $(VENV)/.installed-demo
OUT    ?= results

.PHONY: demo test test-fast chromium warmup lint bench bench-peers docs dist install clean clean-cache

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[urdf,mujoco,sweep,docs,dev,hardware,view]"
	touch $(STAMP) $(DEMO_STAMP)

$(DEMO_STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[urdf,mujoco]"
	touch $(DEMO_STAMP)

install: $(STAMP)

demo: $(DEMO_STAMP)
	$(BIN)/manipctl reproduce --out $(OUT)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples

# the kernels compiled first, once, on both cores (the two test workers would each
# compile what they meet first); warm, that is a few seconds of loading. The 1 kHz
# loops against franka-sim (marker realtime) run alone afterwards, as a lab runs a
# real-time loop on a machine that does nothing else
test: lint chromium
	$(BIN)/manipctl warmup --all
	$(BIN)/python -m pytest -q -rs -n 2 --dist loadfile -m "not realtime"
	$(BIN)/python -m pytest -q -rs -m realtime

# the browser tests (tests/test_view.py) drive Debian's chromium headless: installed here where it
# is missing and we are root (as CI runs); elsewhere they skip, and this says so
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make test: installing Debian's chromium for the browser tests"; \
	    apt-get install -y -qq chromium >/dev/null 2>&1 || { apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }; \
	  else echo "make test: no chromium and not root: the browser tests in tests/test_view.py skip"; fi; }

test-fast: lint
	$(BIN)/manipctl warmup --all
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "not slow and not realtime"
	$(BIN)/python -m pytest -q -m "realtime and not slow"

warmup: $(STAMP)
	$(BIN)/manipctl warmup --all

# warm kernels first: a benchmark measures runs, not the compile after a source change
# (benchmarks/cold.py measures that one, in a cache of its own)
bench: $(STAMP)
	$(BIN)/manipctl warmup --all
	$(BIN)/python benchmarks/run.py

# Drake pins its own numpy and is only a peer to measure against: its own venv
DRAKE_VENV := build/drake-venv
bench-peers: $(DRAKE_VENV)/.installed

$(DRAKE_VENV)/.installed:
	$(PYTHON) -m venv $(DRAKE_VENV)
	$(DRAKE_VENV)/bin/python -m pip install --quiet "drake==1.51.1" numpy example-robot-data
	touch $@

dist: $(STAMP)
	$(BIN)/python -m build --outdir dist

docs: $(STAMP)
	$(BIN)/sphinx-build -b html -W --keep-going docs docs/_build/html

clean: clean-cache
	rm -rf $(VENV) results build dist src/*.egg-info docs/_build docs/auto_examples

# numba's on-disk caches (they do not see edits to helpers in other files)
clean-cache:
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
