# The learnability sweep on one GPU machine (benchmarks/learnability.py), resumable across calls.
#   PHASE=gen    generate_dataset GEN_ARGS into CORPUS (the kit's wheels unpacked first), timed, its
#                floors and label alignment (NO_ALIGN=1: not the alignment); with ORACLE=DIR also
#                its oracle copy (maps from labels)
#   PHASE=train  every spec of SPECS ("HOURS:CONTEXT:TASK:HEAD[:CORPUS[:ARGS]]", e.g.
#                "1:100:pose:temporal", or "1:100:pose:frame::--augment,mirror": ARGS are more
#                flags of learnability.py run, commas for spaces, on top of RUN_ARGS), PAR
#                at a time on the card, until BUDGET seconds pass (a spec cut short resumes from
#                its last epoch in the next call); rows merged into $OUT/learnability.json with
#                the plot, each run's log and its training curve (log.jsonl)
# Figures are recorded with the card's name and the commit.
set -uo pipefail
CORPUS=${CORPUS:-$HOME/learn}
RUNS=${RUNS:-$HOME/learn_runs}
DEVICE=${DEVICE:-cuda}
mkdir -p "$RUNS" "$OUT"
if [ "${PHASE:-train}" = gen ]; then
  START=$(date +%s)
  benchmarks/gpu/rf generate_dataset ${GEN_ARGS:---rooms 10 --subjects 60 --radar rfpose} \
    --device "$DEVICE" --workers ${WORKERS:-12} --render-workers ${RENDER_WORKERS:-3} \
    --out "$CORPUS" --no-progress 2>&1 | tail -5
  echo "generate seconds: $(( $(date +%s) - START ))"
  du -sh "$CORPUS"; df -h "$HOME" | tail -1
  python benchmarks/learnability.py floors "$CORPUS" --out "$OUT/floors_$(basename "$CORPUS").json"
  [ -z "${NO_ALIGN:-}" ] && python benchmarks/learnability.py align "$CORPUS" --out "$OUT/align_$(basename "$CORPUS").json"
  [ -n "${ORACLE:-}" ] && python benchmarks/learnability.py oracle "$CORPUS" "$ORACLE"
  exit 0
fi
one() {  # HOURS:CONTEXT:TASK:HEAD[:CORPUS[:ARGS]]
  IFS=: read -r h c t head corpus args <<< "$1"
  corpus=${corpus:-$CORPUS}; args=${args//,/ }
  tag="$(basename "$corpus")_${h}_${c}_${t}_${head:-frame}$(tr -cd 'a-z0-9' <<< "$args")"
  python benchmarks/learnability.py run --corpus "$corpus" --hours "$h" --contexts "$c" \
    --tasks "$t" --pose-head "${head:-frame}" --device "$DEVICE" --runs "$RUNS" \
    --num-workers ${NW:-3} ${RUN_ARGS:-} $args --out "$RUNS/rows_$tag.json" > "$RUNS/log_$tag.txt" 2>&1
  cp "$RUNS/rows_$tag.json" "$OUT/" 2>/dev/null || true  # a call that ends early still has them
}
export -f one; export CORPUS RUNS DEVICE NW RUN_ARGS OUT
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-$(( $(nproc) / ${PAR:-4} > 0 ? $(nproc) / ${PAR:-4} : 1 ))}
timeout ${BUDGET:-540} bash -c 'printf "%s\n" $SPECS | xargs -P ${PAR:-4} -I{} bash -c "one {}"' || true
nvidia-smi --query-gpu=name,memory.used --format=csv,noheader 2>/dev/null
python benchmarks/learnability.py merge "$RUNS"/rows_*.json --out "$OUT/learnability.json"
python benchmarks/learnability.py plot "$OUT/learnability.json" --out "$OUT/learnability.png" || true
tail -n 3 "$RUNS"/log_*.txt | grep -v "^$" | tail -40
tar -czf "$OUT/logs.tgz" -C "$RUNS" $(cd "$RUNS" && ls log_*.txt */log.jsonl 2>/dev/null) || true
