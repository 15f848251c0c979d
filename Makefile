# seex — all set-up lives here; every target is idempotent and quick when already done.
# The first Python >= 3.11 among these builds .venv; PY=/path/to/python picks another.
PY_CANDIDATES := python3.13 python3.12 python3.11 python3
PY_OK   = [ "$$($(1) -c 'import sys; print(int(sys.version_info >= (3, 11)))' 2>/dev/null)" = 1 ]
PY      ?= $(shell for p in $(PY_CANDIDATES); do $(call PY_OK,$$p) && { command -v $$p; break; }; \
             done)
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
GL_STAMP := $(VENV)/.gl-works
GL_PKGS := libegl1 libgl1 libgles2 libgl1-mesa-dri libosmesa6

.PHONY: setup gl test test-fast test-slurm slurm-local demo study lint bench bench-gpu bench-separation bench-separation-check \
  bench-separation-objects clean

setup: $(STAMP) gl

$(STAMP): pyproject.toml
	@if [ -z "$(PY)" ]; then echo "make setup: no Python >= 3.11 found (tried $(PY_CANDIDATES));" \
	  "install one, or give its path: make setup PY=/path/to/python3.11"; exit 1; fi
	@$(call PY_OK,$(PY)) || { \
	  echo "make setup: PY=$(PY) is not a Python >= 3.11; give one: make setup PY=/path/to/python3.11"; \
	  exit 1; }
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -e '.[dev]'
	@touch $(STAMP)

# Headless rendering for MuJoCo: seex's own probe renders a tiny scene with EGL, then OSMesa
# (a MUJOCO_GL you set is used as it is). If neither works: on Debian as root the GL libraries
# are installed; elsewhere the packages to install are printed and the set-up goes on (toy_reach
# needs no GL; MUJOCO_GL=glfw renders where there is a display). Once a backend works it is not
# probed again.
gl: $(GL_STAMP)

GL_PROBE := $(BIN)/python -c "from seex.envs.gl import ensure_gl_backend; \
  print('MuJoCo renders with', ensure_gl_backend())"

$(GL_STAMP): $(STAMP)
	@if $(GL_PROBE) 2>/dev/null; then touch $@; \
	elif [ -f /etc/debian_version ] && [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "installing the GL libraries for headless MuJoCo: $(GL_PKGS)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(GL_PKGS) >/dev/null \
	    && $(GL_PROBE) && touch $@ || echo "make setup: the GL libraries did not make MuJoCo render;" \
	    "the MuJoCo tasks will say why when they are built"; \
	else \
	  echo "make setup: MuJoCo cannot render headless here (neither EGL nor OSMesa works). Install" \
	    "them (Debian/Ubuntu: sudo apt-get install -y $(GL_PKGS); RHEL/Fedora: sudo dnf install -y" \
	    "mesa-libEGL mesa-dri-drivers mesa-libOSMesa), or set MUJOCO_GL=glfw where there is a" \
	    "display. Going on: toy_reach needs no GL."; \
	fi

# Two test workers (pytest-xdist), one torch thread each (tests/conftest.py); whole files go to
# one worker, so a file's fixtures are built once. TEST_WORKERS=0 runs in this process.
TEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test: setup
	$(PYTEST) -m "not slurm"

test-fast: setup
	$(PYTEST) -m "not slow and not slurm"

# A one-node SLURM on this machine (Debian's slurm-wlm and munge; needs root): the scheduler
# that `make test-slurm` runs against. Idempotent (bench/slurm/local.sh).
slurm-local:
	@bash bench/slurm/local.sh

# The cluster path against a running SLURM (make slurm-local first): sweeps through
# submitit_slurm, a requeued pre-training, the GPU launcher's submission script. Fails, never
# skips, when no SLURM node is up. Minutes; not part of `make test`.
test-slurm: setup
	SEEX_TEST_SLURM=1 $(BIN)/python -m pytest -q -m slurm tests/slurm

# DEMO_ARGS: seex demo options, e.g. make demo DEMO_ARGS="seed=1" (seex demo --help).
DEMO_ARGS ?=
demo: setup
	$(BIN)/seex demo $(DEMO_ARGS)

# The paper's claims in miniature (docs/results.md): runs, analyses and report into
# results/cpu_study/; resumable (run it again to continue). Its measured time on 2 cores without
# native bf16 is in docs/results.md.
study: setup
	$(BIN)/seex study

# Every benchmark whose figure the README quotes, in order; each writes bench/results/*.json.
# Slow (the paper-preset updates take a while on a CPU); not part of `make test`.
UPDATE_AGENTS := seex dreamer seex:extrinsic plan2explore seex@intrinsic.heads=10
BENCH_DEVICE  ?= cpu
# One torch thread for the small preset and the micro-benchmarks; the paper preset uses both cores.
BENCH_THREADS ?= 1
# The first pipeline that logged its speed (issue 7's baseline), measured beside this code.
PIPELINE_BASELINE := 4876446

bench: setup
	$(BIN)/python bench/envs.py
	$(BIN)/python bench/collect.py --task walker_walk --workers 1 2 --render fast
	$(BIN)/python bench/pipeline.py --baseline-commit $(PIPELINE_BASELINE) --render fast \
	  --threads $(BENCH_THREADS)
	$(BIN)/python bench/update.py --presets small --agents $(UPDATE_AGENTS) --device $(BENCH_DEVICE) \
	  --threads $(BENCH_THREADS) --rounds 3
	$(BIN)/python bench/update.py --presets paper --agents $(UPDATE_AGENTS) --device $(BENCH_DEVICE) \
	  --threads 2 --repeats 1 --warmup 1 --rounds 2 --out bench/results/update_paper_2threads.json
	SEEX_GLIBC_DEFAULTS=1 $(BIN)/python bench/update.py --presets small --agents seex dreamer \
	  seex:extrinsic --device $(BENCH_DEVICE) --threads $(BENCH_THREADS) --rounds 3 \
	  --out bench/results/update_glibc_defaults.json
	SEEX_GLIBC_DEFAULTS=1 $(BIN)/python bench/update.py --presets paper --agents seex dreamer \
	  seex:extrinsic plan2explore --device $(BENCH_DEVICE) --threads 2 --repeats 1 --warmup 1 \
	  --rounds 2 --out bench/results/update_paper_2threads_glibc_defaults.json
	$(BIN)/python bench/faults.py --preset paper --agent seex --threads 2 batch_size=25
	$(BIN)/python bench/knn.py
	$(BIN)/python bench/mix.py --threads $(BENCH_THREADS)
	$(BIN)/python bench/decoder.py --threads $(BENCH_THREADS)
	$(BIN)/python bench/disagreement.py --threads $(BENCH_THREADS)
	$(BIN)/python bench/heads.py --threads $(BENCH_THREADS)
	$(BIN)/python bench/roofline.py --preset small --agents dreamer plan2explore seex --threads 2 \
	  --repeats 3 --out bench/results/roofline_small_fp32.json
	$(BIN)/python bench/roofline.py --preset small --agents dreamer plan2explore seex --threads 2 \
	  --repeats 3 --precision bf16 --out bench/results/roofline_small_bf16.json
	$(BIN)/python bench/roofline.py --preset paper --agents seex plan2explore dreamer --threads 2 \
	  --repeats 2 --out bench/results/roofline_paper_fp32.json
	$(BIN)/python bench/scaling.py --preset small --agent seex --threads 2 --repeats 3 \
	  --out bench/results/scaling_small_fp32.json --plot docs/img/scaling.png
	@if [ -n "$(REFERENCE)" ]; then $(BIN)/python bench/update.py --presets paper \
	  --agents plan2explore seex --reference $(REFERENCE) --threads 2 --repeats 1 --warmup 1 \
	  --no-peak --out bench/results/update_paper_reference.json; \
	else echo "REFERENCE=<a checkout of mazpie/mastering-urlb> also times the reference's update"; fi

# On a machine with a CUDA GPU (a few minutes): the paper preset's update of SeeX, Dreamer and
# Plan2Explore in bf16, a short SeeX pre-training with environment workers, and the roofline of
# the update (the card's name, its measured bf16 and fp32 peaks, each stage's efficiency); writes
# bench/results/gpu_<card>.json. Target: a SeeX paper update <= 100 ms on an H100-class card.
bench-gpu: setup
	$(BIN)/python bench/gpu.py

# The separation curve of the README (about 7 minutes on one thread).
bench-separation: setup
	$(BIN)/python bench/separation.py --threads 1 --updates 900 --eval-every 150 \
	  --out bench/results/separation_toy_small.json --strip docs/img/separation-toy.png

# The separation study's research target, a benchmark criterion (not a test): after 700 updates
# the mask picks the agent and not its look-alike, and the zero-action control does not.
# Exits 1 while the target is not met (about 10 minutes on 2 cores).
bench-separation-check: setup
	$(BIN)/python bench/separation.py --threads 2 --updates 700 --eval-every 700 --check
	$(BIN)/python bench/separation.py --threads 2 --updates 700 --eval-every 700 --zero-actions \
	  --check

# The learning criterion of the separation (a benchmark, not a test: 500 small-preset updates
# take 11 minutes of one core of a CPU without native bf16): after 500 updates with Exo-Rec
# ramped in over updates 100-200, the mask takes the two moving discs (IoU >= 0.5) and leaves
# the video (mask area <= 0.25). Exits 1 while it is not met.
bench-separation-objects: setup
	$(BIN)/python bench/separation.py --threads 1 --updates 500 --eval-every 500 --target objects \
	  --check world_model.separation_delay=100 world_model.separation_ramp=100

lint: setup
	$(BIN)/ruff check seex tests bench

clean:
	rm -rf $(VENV) .pytest_cache
