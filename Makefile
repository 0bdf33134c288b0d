# Two entry points on a fresh machine: `make demo` (the main job on built-in defaults) and `make test`.
# Each creates .venv and installs the project into it first.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast install model model-e2e models-v2 finetune-v2 soup-e2e-v2 soup-compact-v2 decoupled-v2 triplets intrinsic ablations fusion shadow-edges clean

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

# The first-generation networks (estimator/assets/v1/, where the fine-tunes start): 170 training panoramas, the
# four-stage network (45 min here), then the end-to-end model from its run (42 min), into runs/ only. Nothing
# here writes estimator/assets/: what ships is the decoupled generation (`make decoupled-v2`), and replacing it
# is a person's commit after `make fusion` has proposed the cards.
DATA ?= data
RUN ?= runs/sunnet-compact
E2E_RUN ?= runs/e2e-compact
model: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/train-panoramas.yaml --out $(DATA)/train-pano --count 131 --seed 1000 --resume
	$(BIN)/sunlit render estimator/recipes/train-panoramas-clouds.yaml --out $(DATA)/train-pano-clouds --count 39 --seed 2000 --resume
	$(BIN)/sunlit train single estimator/recipes/train-compact.yaml --data $(DATA)/train-pano $(DATA)/train-pano-clouds --out $(RUN)

model-e2e: $(STAMP)
	$(BIN)/sunlit train e2e estimator/recipes/train-e2e-compact.yaml --data $(DATA)/train-pano $(DATA)/train-pano-clouds --out $(E2E_RUN)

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
# soup, kept in estimator/assets/lineage/ with their sha256) trained 12 epochs with the decoupled sun loss,
# 22 + 28 min, into runs/.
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

# The cast-shadows cue's edge classifier (docs/cues.md): 240 four-frame walks through the training scene families
# under the training skies, with their shading and normal passes (seeds 95000+; about 40 minutes with 2 workers),
# each edge below the horizon labelled from the passes, and a small perceptron fitted on the pixels alone.
shadow-edges: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/shadow-edge-sequences.yaml --out $(DATA)/shadow-edges --count 240 --seed 95000 --workers 2 --resume
	$(BIN)/sunlit train shadow-edges --data $(DATA)/shadow-edges --out estimator/assets/shadow_edges.json

# The fusion's calibration and the release's test figures (docs/cues.md), on footage shaped like what users bring:
# panoramas of the held-out park scene family under Blender's multiple-scattering sky, each cut into a
# continuous pan with its poses, a locked-off plate without poses and eight random views (--paths), plus walks
# rendered through the park and down the lanes of the held-out village family; the camera responses are the
# training's.
# Validation is the pool VAL_DATA, what one session renders (about 75 minutes here): 71000/72000 rendered for
# validation (panoramas at SEED, walks at SEED + 500), walks down the held-out village lanes (73000), and the
# three latest spent test splits 100000+, 102000+ and 104000+ (village walks 101000+, 103000+, 105000+), 712
# pieces. The test split adds village walks at TEST_SEED + 1000. About 8 + 8 minutes of rendering per 48
# panoramas and 16 walks here (a village walk takes 40-60 s), then the calibration on validation (every
# cue's width and outlier rate and the confidence's map, per camera kind, with its 4-fold cross-validated figures;
# its pieces take about 3 s each) and the test split reported once. Both evaluations write their report (with
# the recipes, seeds and counts of the footage) and propose the cards beside it (proposed-*.json, with the
# difference from estimator/assets/ printed); validation also names the default method by the rule in
# estimator/core/inference.py. Shipping is copying the proposals over estimator/assets/ and committing them.
# Test splits are scored once each, then spent; the latest three join the pool, and an older one leaves it
# as a newer one joins (on 2026-12-22 the splits 86000+, 88000+ and 96000+ left it, a pool of 1208 pieces
# needing some 3.5 hours of renders, and the shipped card was fitted on 98000+, 100000+ and 102000+; 104000+,
# this release's test split, then took 98000+'s place). Spent: 80000+ and 81000+ (81000+ was scored about seven times), then
# 82000+ to 104000+ by even thousands (village walks at TEST_SEED + 1000); never 94000, whose village walks
# would be drawn from the seeds 95000+ of the shadow-edge renders. docs/results.md lists which release scored
# which split.
# The cues read from the scene (the cast shadows) are calibrated on the training families' panoramas as well
# (SCENE_DATA: the first 80 of the training recipe's seed 5000, cues only, no network), so that they are trusted
# as they fare across scenes, not only in the park.
TEST_SEED ?= 106000
SCENE_DATA := $(DATA)/scene-cue-pano
FUSION_PATHS := pan,static,random
VAL_DATA := $(DATA)/val-pano $(DATA)/val-walks $(DATA)/val-village \
	$(DATA)/test-pano-100000 $(DATA)/test-walks-100000 $(DATA)/test-village-101000 \
	$(DATA)/test-pano-102000 $(DATA)/test-walks-102000 $(DATA)/test-village-103000 \
	$(DATA)/test-pano-104000 $(DATA)/test-walks-104000 $(DATA)/test-village-105000
TEST_VILLAGE_SEED = $(shell echo $$(( $(TEST_SEED) + 1000 )))
TEST_DATA = $(DATA)/test-pano-$(TEST_SEED) $(DATA)/test-walks-$(TEST_SEED) $(DATA)/test-village-$(TEST_VILLAGE_SEED)
fusion: $(STAMP)
	$(BIN)/sunlit render estimator/recipes/val-panoramas.yaml --out $(DATA)/val-pano --count 48 --seed 71000 --workers 2 --resume
	$(BIN)/sunlit render estimator/recipes/val-walk-sequences.yaml --out $(DATA)/val-walks --count 16 --seed 72000 --workers 2 --resume
	$(BIN)/sunlit render estimator/recipes/val-village-sequences.yaml --out $(DATA)/val-village --count 24 --seed 73000 --workers 2 --resume
	for s in 100000 102000 104000 $(TEST_SEED); do \
	  $(BIN)/sunlit render estimator/recipes/val-panoramas.yaml --out $(DATA)/test-pano-$$s --count 48 --seed $$s --workers 2 --resume && \
	  $(BIN)/sunlit render estimator/recipes/val-walk-sequences.yaml --out $(DATA)/test-walks-$$s --count 16 --seed $$(( s + 500 )) --workers 2 --resume \
	  || exit 1; done
	for s in 101000 103000 105000 $(TEST_VILLAGE_SEED); do \
	  $(BIN)/sunlit render estimator/recipes/val-village-sequences.yaml --out $(DATA)/test-village-$$s --count 16 --seed $$s --workers 2 --resume \
	  || exit 1; done
	$(BIN)/sunlit render estimator/recipes/train-panoramas-v2.yaml --out $(SCENE_DATA) --count 80 --seed 5000 --workers 2 --resume
	$(BIN)/sunlit eval estimator --method fused --data $(VAL_DATA) --paths $(FUSION_PATHS) --out docs/eval/fused-validation-footage --calibrate --record-fusion-card validation --scene-cue-data $(SCENE_DATA)
	$(BIN)/sunlit eval estimator --method fused --data $(TEST_DATA) --paths $(FUSION_PATHS) --out docs/eval/fused-test-$(TEST_SEED) --fusion-card docs/eval/fused-validation-footage/proposed-fusion.json --record-fusion-card test
