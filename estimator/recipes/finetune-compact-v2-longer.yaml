# The shipped fine-tuned four-stage network trained 12 epochs more (a candidate; docs/results.md says whether
# it shipped): its early-stopping curve was still falling when the first fine-tune's one-cycle schedule ended
# (41.88 deg at epoch 12). Starts from that fine-tune (estimator/assets/lineage/sunnet-finetune-v2.onnx, which
# was estimator/assets/sunnet-compact.onnx when this ran: the card records its sha256), at a third of the first
# fine-tune's peak learning rate; about 25 minutes on 2026-12-17.
base: finetune-compact-v2.yaml
init_from: estimator/assets/lineage/sunnet-finetune-v2.onnx
lr: 0.0001
