# The shipped fine-tuned four-stage network trained 12 epochs more with the decoupled sun loss (a candidate;
# docs/results.md says whether it shipped). Under Eq. 4.4's cosine the best answer for a crop whose azimuth the
# network cannot tell is the mean of the possible suns, which points up: on the validation footage the shipped
# network answers low suns at a median 58 deg and suns of 15-35 deg at 73 deg while its azimuth there is a
# median 8 deg off. The decoupled loss learns the elevation by its own L1 term and the azimuth by the cosine of
# the horizontal parts (estimator/losses.py). Starts from the shipped network (estimator/assets/, the card
# records its sha256) at the first fine-tune's learning rate: the output has to move, not just settle.
# About 25 minutes of training on a free 2-core CPU.
base: finetune-compact-v2.yaml
init_from: estimator/assets/sunnet-compact.onnx
loss: decoupled
