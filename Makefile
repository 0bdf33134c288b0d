# Two entry points on a fresh machine: `make demo` (the main job on built-in defaults) and `make test`.
# Each creates .venv and installs the project into it first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast install model model-e2e models-v2 finetune-v2 soup-e2e-v2 soup-compact-v2 decoupled-v2 triplets intrinsic ablations fusion clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/pip install --quiet -e '.[render,train,ray,dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/sunlit demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The fast tier: the pure core and the CLI on tiny inputs, no Blender renders, no training (about a minute).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow"

clean:
	rm -rf $(VENV) build *.egg-info

# The shipped networks' recipes: 170 training panoramas, the four-stage network (45 min here), then the
# end-to-end model from its run (42 min). `make fusion` then records both networks' validation and test
# figures into their cards (what --method auto compares).
DATA ?= data
RUN ?= runs/sunnet-compact
E2E_RUN ?= runs/e2e-compact
model: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/train-panoramas.yaml --out $(DATA)/train-pano --count 131 --seed 1000 --resume
	$(BIN)/sunlit render estimator/recipes/train-panoramas-clouds.yaml --out $(DATA)/train-pano-clouds --count 39 --seed 2000 --resume
	$(BIN)/sunlit train single estimator/recipes/train-compact.yaml --data $(DATA)/train-pano $(DATA)/train-pano-clouds --out $(RUN)
	cp $(RUN)/model.onnx estimator/assets/sunnet-compact.onnx
	cp $(RUN)/model.json estimator/assets/sunnet-compact.json

model-e2e: $(STAMP)
	$(BIN)/sunlit train e2e estimator/recipes/train-e2e-compact.yaml --data $(DATA)/train-pano $(DATA)/train-pano-clouds --out $(E2E_RUN)
	cp $(E2E_RUN)/model.onnx estimator/assets/e2e-compact.onnx
	cp $(E2E_RUN)/model.json estimator/assets/e2e-compact.json

# The second-generation candidates (docs/results.md): 1650 realistic training panoramas (86 min here), the
# four-stage network (28 min), the end-to-end model from its trunk (28 min), into runs/ only. They ship (copy
# into estimator/assets/, then `make fusion`) only where the validation footage says they beat the shipped
# ones; on the first run it did not, so the test footage was not spent on them.
models-v2: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/train-panoramas-v2.yaml --out $(DATA)/train-pano-v2 --count 1650 --seed 2000 --workers 2 --resume
	$(BIN)/sunlit train single estimator/recipes/train-compact-v2.yaml --data $(DATA)/train-pano-v2 --out runs/sunnet-compact-v2
	$(BIN)/sunlit train e2e estimator/recipes/train-e2e-compact-v2.yaml --data $(DATA)/train-pano-v2 --out runs/e2e-compact-v2

# The second-generation networks by fine-tuning (docs/results.md): the same 1650 panoramas (41 min here with
# 2 workers on 2026-12-17, 105 min on the slow day before), then the first shipped networks
# (estimator/assets/v1/, rebuilt in torch from their ONNX files) trained on them into runs/ only: the e2e
# model 25 min on 2026-12-17 (58 min on the slow day), the four-stage network about 2 min an epoch for 12
# epochs that day; a cut run continues where it stopped. They ship as models-v2 says (the four-stage one did).
FT_RUN ?= runs/sunnet-finetune-v2
FT_E2E_RUN ?= runs/e2e-finetune-v2
finetune-v2: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/train-panoramas-v2.yaml --out $(DATA)/train-pano-v2 --count 1650 --seed 2000 --workers 2 --resume
	$(BIN)/sunlit train e2e estimator/recipes/finetune-e2e-compact-v2.yaml --data $(DATA)/train-pano-v2 --out $(FT_E2E_RUN) $(if $(wildcard $(FT_E2E_RUN)/last.pt),--resume)
	$(BIN)/sunlit train single estimator/recipes/finetune-compact-v2.yaml --data $(DATA)/train-pano-v2 --out $(FT_RUN) $(if $(wildcard $(FT_RUN)/last.pt),--resume)

# The e2e weight soup (docs/results.md): after finetune-v2, the same fine-tune with seed 1 (29 min on
# 2026-12-17), then the average of the two runs' best weights, exported into runs/e2e-soup-v2 (seconds).
soup-e2e-v2: finetune-v2
	$(BIN)/sunlit train e2e estimator/recipes/finetune-e2e-compact-v2-seed1.yaml --data $(DATA)/train-pano-v2 --out $(FT_E2E_RUN)-seed1 $(if $(wildcard $(FT_E2E_RUN)-seed1/last.pt),--resume)
	$(BIN)/sunlit train soup $(FT_E2E_RUN) $(FT_E2E_RUN)-seed1 --out runs/e2e-soup-v2

# The same for the four-stage network: its fine-tune with seed 1, averaged with the first run's weights into
# runs/sunnet-soup-v2 (a candidate; docs/results.md says whether it shipped).
soup-compact-v2: finetune-v2
	$(BIN)/sunlit train single estimator/recipes/finetune-compact-v2-seed1.yaml --data $(DATA)/train-pano-v2 --out $(FT_RUN)-seed1 $(if $(wildcard $(FT_RUN)-seed1/last.pt),--resume)
	$(BIN)/sunlit train soup $(FT_RUN) $(FT_RUN)-seed1 --out runs/sunnet-soup-v2

# The shipped networks (docs/results.md): the networks shipped before them (the four-stage fine-tune and the e2e
# soup, committed in docs/eval/models-v2-candidate/) trained 12 epochs with the decoupled sun loss, 22 + 28 min.
decoupled-v2: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/train-panoramas-v2.yaml --out $(DATA)/train-pano-v2 --count 1650 --seed 2000 --workers 2 --resume
	$(BIN)/sunlit train single estimator/recipes/finetune-compact-v2-decoupled.yaml --data $(DATA)/train-pano-v2 --out $(FT_RUN)-decoupled $(if $(wildcard $(FT_RUN)-decoupled/last.pt),--resume)
	$(BIN)/sunlit train e2e estimator/recipes/finetune-e2e-compact-v2-decoupled.yaml --data $(DATA)/train-pano-v2 --out $(FT_E2E_RUN)-decoupled $(if $(wildcard $(FT_E2E_RUN)-decoupled/last.pt),--resume)

# The Chapter 3 experiment and the shipped intrinsic model (docs/results.md): 480 primitive and 240 realistic
# triplets at 128x128 (about 67 min here with 2 workers), the compact U-Net for 20 minutes, Table 3.1's
# statistics per dataset and split, recorded into the card; the model ships as intrinsic/assets/intrinsic-compact.*
INTRINSIC_RUN ?= runs/intrinsic-compact
TRIPLETS := $(DATA)/tri-prim $(DATA)/tri-real
triplets: $(STAMP)
	$(BIN)/sunlit render intrinsic/recipes/primitive-128.yaml --out $(DATA)/tri-prim --count 480 --seed 300 --workers 2 --resume
	$(BIN)/sunlit render intrinsic/recipes/realistic-128.yaml --out $(DATA)/tri-real --count 240 --seed 400 --workers 2 --resume

intrinsic: triplets
	$(BIN)/sunlit train intrinsic intrinsic/recipes/train-compact.yaml --data $(TRIPLETS) --out $(INTRINSIC_RUN) $(if $(wildcard $(INTRINSIC_RUN)/last.pt),--resume)
	$(BIN)/sunlit eval intrinsic --checkpoint $(INTRINSIC_RUN)/best.pt --data $(TRIPLETS) --out docs/eval/intrinsic --record-card
	cp $(INTRINSIC_RUN)/model.onnx intrinsic/assets/intrinsic-compact.onnx
	cp $(INTRINSIC_RUN)/model.json intrinsic/assets/intrinsic-compact.json

# Section 3.5's ablations (docs/results.md): four variants of the recipe, 10 minutes of training each.
ablations: triplets
	$(BIN)/python benchmarks/intrinsic_ablations.py --data $(TRIPLETS) --minutes 10 --out runs/intrinsic-ablations

# The fusion's calibration (docs/cues.md): render the validation and test footage (a scene family, sky and
# camera responses that no training recipe uses; about 45 + 20 minutes on a fast day here (96 validation
# sequences at about 28 s each with 2 workers, 40 test sequences); on a slow one with
# 2 workers the validation split took 78 min before sequences kept their synced scene, 30 test sequences 28
# min after), calibrate on validation, report the test split once; both land in
# estimator/assets/fusion.json, which --method auto reads. The linear renders do not depend on the camera
# pipeline, and --develop draws each camera from (seed, index), so render plus develop gives the committed
# reports' footage (checked: on a re-render the shipped networks give their recorded overall figures).
# MODELS names the shipped networks' generation in the report folders.
MODELS ?= v2-decoupled
fusion: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/val-sequences.yaml --out $(DATA)/val-seq --count 96 --seed 70000 --workers 2 --resume
	$(BIN)/sunlit render estimator/recipes/val-sequences.yaml --develop $(DATA)/val-seq
	$(BIN)/sunlit render estimator/recipes/val-sequences.yaml --out $(DATA)/test-seq --count 40 --seed 81000 --workers 2 --resume
	$(BIN)/sunlit render estimator/recipes/val-sequences.yaml --develop $(DATA)/test-seq
	$(BIN)/sunlit eval estimator --method fused --data $(DATA)/val-seq --out docs/eval/fused-validation-models-$(MODELS) --calibrate --record-fusion-card validation
	$(BIN)/sunlit eval estimator --method fused --data $(DATA)/test-seq --out docs/eval/fused-test-models-$(MODELS) --record-fusion-card test
