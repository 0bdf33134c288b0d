# The second member of the e2e weight soup (`make soup-e2e-v2`, docs/results.md): the fine-tune of
# finetune-e2e-compact-v2.yaml with another seed (other batches, other early-stopping cuts), from the same first
# shipped model, so that the two runs' weights can be averaged. 28.5 minutes of training on 2026-12-17.
base: finetune-e2e-compact-v2.yaml
seed: 1
