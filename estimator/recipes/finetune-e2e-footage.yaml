# The shipped e2e model fine-tuned on footage shaped like what users bring (issue #29): a third of the
# training sequences cut as locked-off plates (one view repeated, as a static camera films), the rest as pans
# of 30-360 deg, from fresh training panoramas of the v2 recipe (train-panoramas-v2.yaml, seeds 5000+, never
# rendered before: each round's data is new). Starts from what ships (estimator/assets/lineage/e2e-decoupled-v2.onnx, the same bytes) at
# the fine-tune's learning rates; early stopping on the held-back panoramas (every 11th). It ships only where
# the footage validation (`make fusion`'s validation footage) says it beats the shipped model.
# Tried 2026-12-17 on 330 fresh panoramas (seeds 5000-5329), 3 epochs of 60 steps on the 2-core CPU before it
# was stopped: the best epoch (the first) made the network alone worse on the validation footage (median 36.5
# against the shipped 29.1 deg; static plates 46.2 against 44.7) and the fused default too (15.0 against 14.6);
# it did not ship (docs/eval/e2e-footage-finetune/: report.txt, training-log.csv). More panoramas and epochs (a GPU) are the
# next try.
base: finetune-e2e-compact-v2-decoupled.yaml
init_from: estimator/assets/lineage/e2e-decoupled-v2.onnx
static_share: 0.33
epochs: 10
max_minutes: 22
