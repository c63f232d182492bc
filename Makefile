# Two entry points, each does its own set-up on a fresh machine with Python 3.11:
#   make run    the whole workflow on config.yaml (synthetic subjects generated on the fly)
#   make test   the test suite
PYTHON ?= python3.11
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
CORES ?= all
PROFILE_ARGS ?=
# GPU job slots (workflow/profiles/default/config.yaml): the CUDA devices torch sees; without CUDA the CPU count
GPUS ?= $(shell $(VENV)/bin/python -c "import hairlib.device as d; print(d.gpu_slots())" 2>/dev/null || echo 1)
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test venv lint bench clean mediapipe-venv bpy-venv slurm-up slurm-down

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.lock
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (set PYTHON=...)"; exit 1; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -c requirements.lock -e ".[test]"
	$(BIN)/python -m pip install --quiet --no-deps -c requirements.lock h3ds  # its opencv-python would shadow cv2
	$(BIN)/python -c "import torch, hairlib, mitsuba, pxr, cv2, snakemake; print('environment ok: torch', torch.__version__)"
	touch $(STAMP)

# mediapipe 0.10.21 (the last release with bundled face-mesh models) pins numpy < 2 and its own
# OpenCV, so the 'mediapipe' landmark backend runs in a venv of its own, made only when the
# config uses that backend or the 'portrait' mask backend (or a non-synthetic subject leaves one at 'auto').
MP_VENV ?= .venv-mediapipe
$(MP_VENV)/.installed:
	$(PYTHON) -m venv $(MP_VENV)
	$(MP_VENV)/bin/python -m pip install --quiet mediapipe==0.10.21
	touch $@

mediapipe-venv: $(MP_VENV)/.installed

# bpy 4.5 (Blender as a Python module, Python 3.11) writes the Alembic groom export (config key
# export.formats: abc) and reads every export back in tests/test_export.py; its own venv, made only
# when the config asks for abc (or by hand: make bpy-venv).
BPY_VENV ?= .venv-bpy
$(BPY_VENV)/.installed:
	$(PYTHON) -m venv $(BPY_VENV)
	$(BPY_VENV)/bin/python -m pip install --quiet bpy==4.5.15
	touch $@

bpy-venv: $(BPY_VENV)/.installed

# a one-node SLURM cluster on this machine (Debian slurm-wlm + munge; as root) for the slurm profile
slurm-up:
	$(BIN)/python -m hairlib.pipeline.slurm up
slurm-down:
	$(BIN)/python -m hairlib.pipeline.slurm down

run: $(STAMP)
	@if $(BIN)/python -c "import os, sys, yaml; c = yaml.safe_load(open('config.yaml')); ss = c.get('subjects', []); mb = lambda s: (s.get('masks') or {}).get('backend', 'auto'); sys.exit(0 if any((s.get('landmarks') or {}).get('backend', 'auto') == 'mediapipe' or ((s.get('landmarks') or {}).get('backend', 'auto') == 'auto' and s.get('kind') != 'synthetic') or mb(s) == 'portrait' or (mb(s) == 'auto' and s.get('kind') != 'synthetic' and not s.get('synthetic_video') and not (s.get('kind') == 'multiview' and os.path.isdir(os.path.join(s.get('path', ''), 'masks', 'hair')))) for s in ss) else 1)"; then $(MAKE) mediapipe-venv; fi
	@if $(BIN)/python -c "import sys, yaml; c = yaml.safe_load(open('config.yaml')); sys.exit(0 if 'abc' in ((c.get('export') or {}).get('formats') or []) else 1)"; then $(MAKE) bpy-venv; fi
	$(BIN)/python -m hairlib.pipeline.batch $(BIN)/snakemake --keep-going --cores $(CORES) --resources gpu=$(GPUS) --configfile config.yaml $(PROFILE_ARGS)
	$(BIN)/snakemake --report results/report.html --cores $(CORES) --configfile config.yaml $(PROFILE_ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q tests; rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 1; fi; exit $$rc

# snakemake --lint, failing on any lint not in .ci/lint-allow.txt (per-rule conda envs are not
# used: every rule runs in the Makefile's .venv)
lint: $(STAMP)
	$(BIN)/python .ci/lint.py $(BIN)/snakemake

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf results logs .snakemake  # benchmarks/reports/ is tracked; job TSVs live in results/benchmarks/
