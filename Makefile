# stairloc — the two quick-start commands are `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: install install-base demo test lint clean

# Full development install: runtime + [train] (torch, from this machine's local wheels) + [dev].
$(BIN)/.stamp-full: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[train,dev]"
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

lint: $(BIN)/.stamp-full
	$(BIN)/ruff check .

clean:
	rm -rf runs build *.egg-info .pytest_cache .ruff_cache
