#!/usr/bin/env bash
# What the radar shows against what the learner learns: one scene set (GEN_ARGS, the same seeds)
# rendered by each radar of RADARS, the same learnability run (RUN_ARGS) trained on each, the runs
# side by side on one card (each starts as soon as its corpus is written), and the window probes
# (benchmarks/pose_probe.py) over all the corpora. Meant to run detached (benchmarks/gpu/background.sh)
# from a copy of the tree, with the kit on PYTHONPATH; rows, logs and probes under OUT/RADAR.
#   RADARS="rfpose hires" GEN_ARGS="--rooms 20 --subjects 334 --duration 10 --storage float16"
#   RUN_ARGS="--epochs 10 --batch-frames 960 --width 16" SPECS="9:30:pose:frame" OUT=DIR
#   PAR=2: the specs of one radar two at a time (default one); NAME=upper: corpora $HOME/NAME_RADAR;
#   PROBE=0: no probes (their cores go to the runs' loaders)
set -uo pipefail
OUT=${OUT:?a directory for the results}
RADARS=${RADARS:-rfpose hires}
GEN_ARGS=${GEN_ARGS:---rooms 20 --subjects 334 --sequences-per-subject 2 --duration 10 --storage float16}
RUN_ARGS=${RUN_ARGS:---epochs 10 --batch-frames 960 --width 16 --augment mirror --lr-schedule cosine --roi-window-m 2.4}
SPECS=${SPECS:-9:30:pose:frame}
n=$(wc -w <<< "$RADARS"); per=$(( $(nproc) / (n * ${PAR:-1}) ))
workers=${WORKERS:-$(( $(nproc) > 4 ? $(nproc) - 4 : 0 ))}
corpora=()
for radar in $RADARS; do
  corpus=$HOME/${NAME:-upper}_$radar; corpora+=("$corpus"); mkdir -p "$OUT/$radar"
  date; echo "generating $radar"
  OUT=$OUT/$radar PHASE=gen CORPUS=$corpus NO_ALIGN=1 WORKERS=$workers \
    GEN_ARGS="$GEN_ARGS --radar $radar" bash benchmarks/gpu/learnability.sh
  (OUT=$OUT/$radar PHASE=train CORPUS=$corpus RUNS=$HOME/upper_runs SPECS="$SPECS" PAR=${PAR:-1} \
    NW=$(( per > 2 ? per - 1 : 1 )) OMP_NUM_THREADS=$per BUDGET=${BUDGET:-3000} RUN_ARGS="$RUN_ARGS" \
    bash benchmarks/gpu/learnability.sh > "$OUT/$radar/train.txt" 2>&1) &
done
if [ "${PROBE:-1}" != 0 ]; then
  date; echo "probing"
  OMP_NUM_THREADS=2 timeout "${BUDGET:-3000}" python benchmarks/pose_probe.py "${corpora[@]}" \
    --every "${PROBE_EVERY:-8}" --out "$OUT/pose_probe.json" > "$OUT/probe.txt" 2>&1 &
fi
wait
date; echo "done"
