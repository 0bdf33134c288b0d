#!/bin/bash
# The Chapter 3 paper configuration on one GPU machine, in one go (about 60 minutes on one H100-class GPU):
# render 3000 + 1500 triplets at 288 px with Cycles on the GPU, train the 31 M-parameter U-Net (--preset
# paper) with bfloat16 mixed precision for MINUTES, evaluate on the test split. Without a GPU, render and
# train fall back to the CPU with a warning (far too slow for this recipe: 0.06 triplets/s here).
#   bash intrinsic/recipes/gpu-paper.sh [DATA] [RUN] [MINUTES]
set -euo pipefail
DATA=${1:-data}
RUN=${2:-runs/intrinsic-paper}
MINUTES=${3:-40}
CFG=$(mktemp -d)
sed 's/width: 128/width: 288/; s/height: 128/height: 288/' intrinsic/recipes/primitive-128.yaml > "$CFG/primitive-288.yaml"
sed 's/width: 128/width: 288/; s/height: 128/height: 288/' intrinsic/recipes/realistic-128.yaml > "$CFG/realistic-288.yaml"
sunlit render "$CFG/primitive-288.yaml" --out "$DATA/tri-prim-288" --count 3000 --seed 300 --device gpu --resume
sunlit render "$CFG/realistic-288.yaml" --out "$DATA/tri-real-288" --count 1500 --seed 400 --device gpu --resume
printf 'max_minutes: %s\n' "$MINUTES" > "$CFG/budget.yaml"
sunlit train intrinsic "$CFG/budget.yaml" --preset paper --device auto --data "$DATA/tri-prim-288" "$DATA/tri-real-288" --out "$RUN"
sunlit eval intrinsic --checkpoint "$RUN/best.pt" --data "$DATA/tri-prim-288" "$DATA/tri-real-288" --out "$RUN/eval"
