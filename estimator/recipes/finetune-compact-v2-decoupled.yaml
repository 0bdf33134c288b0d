# The fine-tuned four-stage network of finetune-compact-v2.yaml trained 12 epochs more with the decoupled sun loss (a candidate;
# docs/results.md says whether it shipped). Under Eq. 4.4's cosine the best answer for a crop whose azimuth the
# network cannot tell is the mean of the possible suns, which points up: on the 96 validation sequences the
# network shipped before answers low suns at a median 60.8 deg and suns of 15-35 deg at 73.3 deg while its
# azimuth there is a median 9.4 deg off (docs/eval/elevation-bias-validation-four-stage-v2/). The decoupled loss learns the elevation by its own L1 term and the azimuth by the cosine of
# the horizontal parts (estimator/losses.py). Starts from the network shipped before it (it ran from
# estimator/assets/sunnet-compact.onnx, the same bytes as the file below: the card records the sha256) at the
# first fine-tune's learning rate: the output has to move, not just settle. It shipped (docs/results.md):
# 22 minutes of training on a free 2-core CPU (`make decoupled-v2`).
base: finetune-compact-v2.yaml
init_from: estimator/assets/lineage/sunnet-finetune-v2.onnx
sun_loss: decoupled
