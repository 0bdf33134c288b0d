# The shipped e2e network (the weight soup) trained 12 epochs more with the decoupled sun loss (a candidate;
# docs/results.md says whether it shipped). On the 96 validation sequences the soup answers suns below 15 deg
# at a median 47 deg and suns of 15-35 deg at 61 deg (benchmarks/elevation_bias.py): like the four-stage
# network, it hedges toward the zenith, which Eq. 4.4's cosine rewards when the azimuth is in doubt. The
# decoupled loss (estimator/losses.py) on the aligned mean and on every token; early stopping on that loss.
# Starts from the shipped network (estimator/assets/, the card records its sha256) at the fine-tune's learning
# rates; about 28 minutes of training on a free 2-core CPU.
base: finetune-e2e-compact-v2.yaml
init_from: estimator/assets/e2e-compact.onnx
sun_loss: decoupled
