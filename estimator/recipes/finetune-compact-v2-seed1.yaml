# The second member of a four-stage weight soup (`make soup-compact-v2`, docs/results.md): the fine-tune of
# finetune-compact-v2.yaml with another seed (other batches, other early-stopping crops), from the same first
# shipped network, so that the two runs' weights can be averaged (`sunlit train soup`).
base: finetune-compact-v2.yaml
seed: 1
