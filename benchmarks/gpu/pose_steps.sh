#!/usr/bin/env bash
# The pose error against training steps on one scene set, the training maps held on the card
# (`--heatmap-store device`): the scene set generated (unless CORPUS holds one), the step-time
# A/B of the two heatmap stores alone on the card (benchmarks/heatmap_store.py; AB=0 skips it),
# then the learnability runs of SPECS, PAR at a time, until BUDGET seconds pass. Meant to run
# detached (benchmarks/gpu/background.sh) from a copy of the tree with the kit on PYTHONPATH:
#   OUT=DIR SPECS="9:100:pose:temporal::--epochs,40 9:100:pose:temporal::--epochs,20"
#   RUN_ARGS="--batch-frames 960 --width 16 --augment mirror --lr-schedule cosine
#   --roi-window-m 2.4 --encoder-input window --flip-test --heatmap-store device"
#   bash benchmarks/gpu/pose_steps.sh
set -uo pipefail
OUT=${OUT:?a directory for the results}
CORPUS=${CORPUS:-$HOME/steps_rfpose}
DEVICE=${DEVICE:-cuda}
GEN_ARGS=${GEN_ARGS:---rooms 20 --subjects 334 --sequences-per-subject 2 --duration 15 --storage float16 --radar rfpose}
RUN_ARGS=${RUN_ARGS:---batch-frames 960 --width 16 --augment mirror --lr-schedule cosine --roi-window-m 2.4 --encoder-input window --flip-test --heatmap-store device}
SPECS=${SPECS:?learnability specs, e.g. 9:100:pose:temporal::--epochs,40}
mkdir -p "$OUT"
date
if [ ! -f "$CORPUS/manifest.json" ]; then
  OUT=$OUT PHASE=gen CORPUS=$CORPUS DEVICE=$DEVICE NO_ALIGN=1 WORKERS=${WORKERS:-12} \
    GEN_ARGS="$GEN_ARGS" bash benchmarks/gpu/learnability.sh
fi
date
if [ "${AB:-1}" != 0 ]; then
  OMP_NUM_THREADS=${AB_THREADS:-8} python benchmarks/heatmap_store.py "$CORPUS" --device "$DEVICE" \
    --num-workers "${AB_WORKERS:-$(( $(nproc) > 1 ? $(nproc) - 1 : 1 ))}" ${AB_ARGS:-} \
    --out "$OUT/heatmap_store.json" > "$OUT/heatmap_store.txt" 2>&1
  grep "s a step" "$OUT/heatmap_store.txt"
fi
date
OUT=$OUT PHASE=train CORPUS=$CORPUS DEVICE=$DEVICE RUNS=${RUNS:-$HOME/steps_runs} PAR=${PAR:-2} \
  NW=${NW:-6} BUDGET=${BUDGET:-1200} RUN_ARGS="$RUN_ARGS" SPECS="$SPECS" \
  bash benchmarks/gpu/learnability.sh
date; echo "done"
