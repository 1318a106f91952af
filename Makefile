# stairloc — the two quick-start commands are `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: install install-base demo test test-oldest lint clean models

# Full development install: runtime + [train] (torch, from this machine's local wheels) + [ros]
# (rosbags, for ROS bags) + [dev].
$(BIN)/.stamp-full: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[train,ros,dev]"
	touch $@ $(BIN)/.stamp-base

# Runtime only (numpy, opencv-python-headless, onnxruntime, pyyaml, tqdm): enough for the demo.
$(BIN)/.stamp-base: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $@

install: $(BIN)/.stamp-full
install-base: $(BIN)/.stamp-base

demo: $(BIN)/.stamp-base
	$(BIN)/stairloc demo --out runs/demo

test: $(BIN)/.stamp-full
	$(BIN)/python -m pytest -q

# The torch-free tests once more on the oldest runtime pyproject.toml allows: OpenCV 4.8 (its text
# metrics differ from 5.x's) with numpy 1.26 (the ABI that OpenCV 4.8 was built for).
OLDEST := .venv-oldest
$(OLDEST)/.stamp: pyproject.toml
	test -x $(OLDEST)/bin/python || $(PYTHON) -m venv $(OLDEST)
	$(OLDEST)/bin/python -m pip install --quiet "numpy==1.26.4" \
	    "opencv-python-headless==4.8.1.78" "onnxruntime>=1.17" pyyaml tqdm pytest hypothesis
	$(OLDEST)/bin/python -m pip install --quiet --no-deps -e .
	touch $@

test-oldest: $(OLDEST)/.stamp
	$(OLDEST)/bin/python -m pytest -q -p no:cacheprovider

# The default bundle: synthetic frames + stairs-rf photos, YOLOv5n from scratch, validated on
# stairs-rf and held-out synthetic frames, int8 export.
# Resumable (rerun after an interruption). STAIRS_RF: the stairs-rf YOLO export.
STAIRS_RF ?= ../shared/datasets/stairs-rf
EPOCHS    ?= 60
SYNTH     ?= 300
# 320: the photos are 416, but stairs are large objects; 1.7x faster training and detection.
IMG       ?= 320
# HYP: the detector's training config (configs/train_scratch.yaml trained the shipped one).
HYP       ?= configs/train_scratch.yaml
models: $(BIN)/.stamp-full
	$(BIN)/stairloc models --stairs-rf $(STAIRS_RF) \
	    --work runs/models --out bundles/default --epochs $(EPOCHS) --synth $(SYNTH) --img $(IMG) \
	    $(if $(HYP),--hyp $(HYP))

lint: $(BIN)/.stamp-full
	$(BIN)/ruff check .

clean:
	rm -rf runs build *.egg-info .pytest_cache .ruff_cache $(OLDEST)
