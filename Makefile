# Entry points: `make demo`, `make test`, `make bench`. Each builds the venv itself.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The stages run through $(MIRRORFIT); SETUP is what they need first (the venv). To run the
# demo from another environment: make demo MIRRORFIT=/path/to/mirrorfit PYTHON=... SETUP=
MIRRORFIT ?= $(BIN)/mirrorfit
PYTHON ?= $(BIN)/python
SETUP ?= $(STAMP)
# Each stage runs through $(TIME), which logs its wall and CPU seconds to $(DEMO)/stages.jsonl.
TIME ?= $(PYTHON) benchmarks/run_all.py --time $(DEMO)/stages.jsonl --

.PHONY: demo demo-clean docs-pictures bench test lint sysdeps clean
# A recipe that fails leaves no target behind (the stages themselves write atomically).
.DELETE_ON_ERROR:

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

# ---------------------------------------------------------------------------------------------
# make demo: the whole system on built-in motions, from nothing. Every stage is a target on
# the files of the one before, so `make demo` resumes where it stopped and re-runs only what
# changed. Folder outputs (synth's clips, segment's masks) end in a stamp written after the
# stage succeeded; before a stage runs, what a killed run of it left (the stages' hidden
# .NAME.*.partial files and a half-replaced folder) is removed.
#
#   training clip: walk + wave + babble (seed 1), one video through one camera, with truth
#   test clip:     another wave (seed 2), the same room and suit (synth --seed 0 for both)
#   train-seg on 20 successive frames of the training clip's masks (a user drawing 20 masks)
#   -> segment the test clip -> describe both -> train-rvm -> reconstruct the test clip
#   -> simulate a T-shirt on the reconstructed pose -> composite it into the test video
#   -> evaluate the reconstructed pose against the test clip's true pose.bvh
DEMO := out/demo
DEMO_SIZE := 480x360
DEMO_TRAIN := walk wave babble
DEMO_TRAIN_FRAMES := 150
DEMO_TEST := wave
DEMO_TEST_FRAMES := 150
DEMO_SEG_FRAMES := 0:20
Q := --quiet
# Remove what a killed run left for target $(1): the hidden partial files or folders beside it
# (.NAME.XXXX.partial from mirrorfit/io/atomic.py, .STEM.XXXX.partial.mp4 from VideoWriter).
unpartial = rm -rf $(dir $(1)).$(basename $(notdir $(1))).*partial*

DEMO_TRAIN_BVH := $(DEMO_TRAIN:%=$(DEMO)/motion/train_%.bvh)

# Last, a sweep for leftovers that appeared after a stage's own clean-up: the ffmpeg of a killed
# stage runs in its own process group, survives the kill and may still finish its file.
demo: $(DEMO)/composite.mp4 $(DEMO)/evaluate.txt $(DEMO)/composite_frame.png
	@find $(DEMO) -name '.*partial*' -prune -exec rm -rf {} +
	@echo
	@echo "final video:        $(DEMO)/composite.mp4 (debug overlay: $(DEMO)/composite_debug.mp4)"
	@echo "evaluation report:  $(DEMO)/evaluate.txt, $(DEMO)/evaluate.json, plot $(DEMO)/evaluate.png"
	@echo "input beside output: $(DEMO)/composite_frame.png"
	@echo "stage times:        $(DEMO)/stages.jsonl"

$(DEMO)/motion/train_%.bvh: | $(SETUP)
	$(TIME) $(MIRRORFIT) motion $* --frames $(DEMO_TRAIN_FRAMES) --seed 1 --out $@ $(Q)

$(DEMO)/motion/test.bvh: | $(SETUP)
	$(TIME) $(MIRRORFIT) motion $(DEMO_TEST) --frames $(DEMO_TEST_FRAMES) --seed 2 --out $@ $(Q)

$(DEMO)/train/.complete: $(DEMO_TRAIN_BVH)
	$(call unpartial,$(DEMO)/train); rm -rf $(DEMO)/train
	$(TIME) $(MIRRORFIT) synth $(addprefix --motion ,$^) --size $(DEMO_SIZE) --seed 0 --out $(DEMO)/train $(Q)
	touch $@

$(DEMO)/test/.complete: $(DEMO)/motion/test.bvh
	$(call unpartial,$(DEMO)/test); rm -rf $(DEMO)/test
	$(TIME) $(MIRRORFIT) synth --motion $< --size $(DEMO_SIZE) --seed 0 --out $(DEMO)/test $(Q)
	touch $@

$(DEMO)/seg.npz: $(DEMO)/train/.complete
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) train-seg --video $(DEMO)/train/video.mp4 --masks $(DEMO)/train/masks \
		--frames $(DEMO_SEG_FRAMES) --out $@ $(Q)

$(DEMO)/test_masks/.complete: $(DEMO)/seg.npz $(DEMO)/test/.complete
	$(call unpartial,$(DEMO)/test_masks); rm -rf $(DEMO)/test_masks
	$(TIME) $(MIRRORFIT) segment --video $(DEMO)/test/video.mp4 --model $< --out $(DEMO)/test_masks $(Q)
	touch $@

$(DEMO)/train_features.npz: $(DEMO)/train/.complete
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) describe --video $(DEMO)/train/video.mp4 --masks $(DEMO)/train/masks --out $@ $(Q)

$(DEMO)/test_features.npz: $(DEMO)/test_masks/.complete
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) describe --video $(DEMO)/test/video.mp4 --masks $(DEMO)/test_masks --out $@ $(Q)

$(DEMO)/rvm.npz: $(DEMO)/train_features.npz
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) train-rvm --features $< --pose $(DEMO)/train/pose.bvh \
		--camera $(DEMO)/train/camera.json --video $(DEMO)/train/video.mp4 \
		--skin-masks $(DEMO)/train/skin --out $@ $(Q)

$(DEMO)/reconstructed.bvh: $(DEMO)/rvm.npz $(DEMO)/test_features.npz
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) reconstruct --video $(DEMO)/test/video.mp4 --rvm $< \
		--camera $(DEMO)/test/camera.json --features $(DEMO)/test_features.npz --out $@ $(Q)

$(DEMO)/cloth.npz: $(DEMO)/reconstructed.bvh
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) simulate --pose $< --garment tshirt --out $@ $(Q)

$(DEMO)/composite.mp4: $(DEMO)/cloth.npz $(DEMO)/reconstructed.bvh $(DEMO)/test_features.npz
	$(call unpartial,$@); $(call unpartial,$(DEMO)/composite_debug.mp4)
	$(TIME) $(MIRRORFIT) composite --video $(DEMO)/test/video.mp4 --cloth $< \
		--camera $(DEMO)/test/camera.json --pose $(DEMO)/reconstructed.bvh \
		--debug-out $(DEMO)/composite_debug.mp4 --masks $(DEMO)/test_masks \
		--features $(DEMO)/test_features.npz --out $@ $(Q)

# One evaluate writes the plot and the figures (atomically) and the table (stdout, renamed
# into place last): evaluate.txt stands for all three (whose leftovers are all .evaluate.*).
$(DEMO)/evaluate.txt: $(DEMO)/reconstructed.bvh $(DEMO)/test/.complete
	$(call unpartial,$@)
	$(TIME) $(MIRRORFIT) evaluate --pred $< --label reconstructed --truth $(DEMO)/test/pose.bvh \
		--json $(DEMO)/evaluate.json --plot $(DEMO)/evaluate.png $(Q) > $(DEMO)/.evaluate.txt.partial
	mv $(DEMO)/.evaluate.txt.partial $@

$(DEMO)/composite_frame.png: $(DEMO)/composite.mp4
	$(TIME) $(PYTHON) benchmarks/demo_pictures.py --demo $(DEMO) --out $@

# The README's pictures, from the demo's outputs.
docs-pictures: $(DEMO)/composite_frame.png $(DEMO)/evaluate.txt
	cp $(DEMO)/composite_frame.png docs/composite_frame.png
	cp $(DEMO)/evaluate.png docs/pose_errors.png

demo-clean:
	rm -rf $(DEMO)

# ---------------------------------------------------------------------------------------------
# make bench: every stage's benchmark on a small standard clip -> benchmarks/RESULTS.md.
bench: | $(SETUP)
	$(PYTHON) benchmarks/run_all.py --work out/bench --out benchmarks/RESULTS.md

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: lint
	$(BIN)/pytest

clean:
	rm -rf $(VENV) out
