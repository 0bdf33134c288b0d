# Two entry points on a fresh machine: `make demo` (the main job on built-in defaults) and `make test`.
# Each creates .venv and installs the project into it first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test install model clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/sunlit demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build *.egg-info

# The shipped model's recipe: render the training panoramas, train the compact network, ship its ONNX.
DATA ?= data
RUN ?= runs/sunnet-compact
model: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/train-panoramas.yaml --out $(DATA)/train-pano --count 131 --seed 1000 --resume
	$(BIN)/sunlit render estimator/recipes/train-panoramas-clouds.yaml --out $(DATA)/train-pano-clouds --count 39 --seed 2000 --resume
	$(BIN)/sunlit train single estimator/recipes/train-compact.yaml --data $(DATA)/train-pano $(DATA)/train-pano-clouds --out $(RUN)
	cp $(RUN)/model.onnx estimator/assets/sunnet-compact.onnx
	cp $(RUN)/model.json estimator/assets/sunnet-compact.json
