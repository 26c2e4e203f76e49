# Two entry points: `make demo` and `make test`. Both build the venv themselves.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint sysdeps clean

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory sysdeps
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $(STAMP)

# Headless EGL rendering needs Mesa's EGL and llvmpipe; ffmpeg ships inside imageio-ffmpeg.
sysdeps:
	@if ! ldconfig -p | grep -q 'libEGL.so.1' || ! ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; then \
		echo "installing Mesa EGL (libegl1, libgl1-mesa-dri)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1; \
	fi

demo: $(STAMP)
	$(BIN)/mirrorfit motion walk --frames 90 --out out/demo/walk.bvh
	$(BIN)/mirrorfit synth --motion out/demo/walk.bvh --out out/demo/clip
	$(BIN)/python benchmarks/contact_sheet.py out/demo/clip --out out/demo/contact_sheet.png
	@echo "demo clip: out/demo/clip/video.mp4"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/pytest

clean:
	rm -rf $(VENV) out
