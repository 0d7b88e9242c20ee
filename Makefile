# The two commands of the quickstart: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

export OMP_NUM_THREADS ?= 1
export XLA_FLAGS ?= --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1

.PHONY: demo test test-slow lint bench render-deps reproduce-env clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml constraints.txt
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[dev]"
	touch $(STAMP)

# The exact package versions of constraints-reproduce.txt instead of the library's loose
# ranges, for `htspg reproduce` to give the docs' numbers seed for seed
# (docs/reproducibility.md); run it on a fresh venv, or after `make clean`.
reproduce-env: $(BIN)/python pyproject.toml constraints.txt constraints-reproduce.txt
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -c constraints-reproduce.txt -e ".[dev]"
	touch $(STAMP)

# The quick versions of the paper's 1-D figures (10 seeds, a quarter of the step budget),
# on both cores; the full versions: `htspg reproduce all --executor process --workers 2`.
demo: $(STAMP)
	$(BIN)/htspg reproduce all --quick --executor process --workers 2 --out runs/demo

# the suite on every core, one test file a worker (a file's tests share their fixtures)
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/python -m pytest -q -n auto --dist loadfile

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/compiled_rollout.py

# What `htspg render` and `htspg reproduce hopper-snapshots` need: OSMesa for MuJoCo's
# offscreen rendering on the CPU (Debian's libosmesa6; run as root) and imageio's ffmpeg
# plugin for .mp4 (GIFs need only Pillow).
render-deps: $(STAMP)
	apt-get install -y libosmesa6 || (apt-get update && apt-get install -y libosmesa6)
	$(BIN)/python -m pip install --quiet imageio-ffmpeg

clean:
	rm -rf $(VENV) runs build src/*.egg-info
