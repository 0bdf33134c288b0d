# The e2e weight soup of `make soup-e2e-v2` trained 12 epochs more with the decoupled sun loss (a candidate;
# docs/results.md says whether it shipped). On the 96 validation sequences the soup answers suns below 15 deg
# at a median 47 deg and suns of 15-35 deg at 61 deg (benchmarks/elevation_bias.py): like the four-stage
# network, it hedges toward the zenith, which Eq. 4.4's cosine rewards when the azimuth is in doubt. The
# decoupled loss (estimator/losses.py) on the aligned mean and on every token; early stopping on that loss.
# Starts from the soup (it ran from estimator/assets/e2e-compact.onnx, the same bytes as the file below: the
# card records the sha256) at the fine-tune's learning rates. It shipped (docs/results.md): 27.7 minutes of
# training on a free 2-core CPU (`make decoupled-v2`).
base: finetune-e2e-compact-v2.yaml
init_from: estimator/assets/lineage/e2e-soup-v2.onnx
sun_loss: decoupled
