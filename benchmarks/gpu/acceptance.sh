# Issue-6 acceptance in two calls on one warm machine. STEP=1: the 10 x 30 corpus (CORPUS_ARGS, e.g.
# "--radar rfpose --duration 20") with RENDER_WORKERS render processes (GPU utilisation sampled each
# second into $OUT/gpu_util.csv; WARM=1 first compiles the kernels on a tiny corpus of the same radar,
# so the sampled run starts warm), then inpaint_tgul pretraining for up to PRE_SECONDS. STEP=2:
# pretraining finished (resumed), then pose with fixed features from random init and from the
# checkpoint for each spec of SPECS (FRACTION:EPOCHS:SEEDS), with TASK_ARGS (e.g. "--boxes truth").
# PRE_ARGS=auto: the layout and cuDNN setting that model_profile.sh (run before on this machine)
# found fastest.
export PYTHONPATH=$PWD:$HOME/site WARP_CACHE_PATH=$HOME/warpcache
if [ "$PRE_ARGS" = auto ]; then
  PRE_ARGS=$(python - <<'PY'
import json, pathlib
flags = {"default": "", "cudnn": "--cudnn-algorithms search",
         "channels_last": "--memory-format channels_last",
         "channels_last_cudnn": "--memory-format channels_last --cudnn-algorithms search"}
rates = {}
for f in pathlib.Path.home().joinpath("prof").glob("model_*.json"):
    rows = json.loads(f.read_text())["methods"]
    rates[f.stem[len("model_"):]] = rows[0]["model_only_clips_per_s"]
print(flags[max(rates, key=rates.get)] if rates else "")
PY
)
  echo "PRE_ARGS chosen: '$PRE_ARGS'"
fi
export PRE_ARGS
START=$(date +%s)
if [ "${STEP:-1}" = 1 ]; then
  if [ "${WARM:-0}" = 1 ]; then
    benchmarks/gpu/rf generate_dataset --rooms 1 --subjects 2 --duration 2 --out $HOME/tiny --device cuda $CORPUS_ARGS --no-progress > /dev/null 2>&1
    echo "tiny corpus (cold kernel cache) seconds: $(( $(date +%s) - START ))"
  fi
  nvidia-smi --query-gpu=timestamp,utilization.gpu,memory.used --format=csv,noheader,nounits -l 1 > $OUT/gpu_util.csv &
  SMI=$!
  WORKERS=${WORKERS:-12} GEN_ARGS="$CORPUS_ARGS --render-workers ${RENDER_WORKERS:-3} --no-progress" bash benchmarks/gpu/generate.sh 2>&1 | grep -v "^+"
  kill $SMI
  # A failed multi-process run leaves a partial corpus: the same command without render workers resumes it.
  benchmarks/gpu/rf validate_dataset $HOME/c10 > /dev/null 2>&1 || { GEN_ARGS="$CORPUS_ARGS --no-progress" bash benchmarks/gpu/generate.sh 2>&1 | grep -v "^+"; }
  timeout ${PRE_SECONDS:-360} env PHASE=pre PRE_EPOCHS=${PRE_EPOCHS:-15} bash benchmarks/gpu/pretrain_vs_random.sh 2>&1 | grep -v "^+"
  cp $HOME/runs/inpaint_tgul/log.jsonl $OUT/pretrain_log.jsonl 2>/dev/null
else
  PRE_EPOCHS=${PRE_EPOCHS:-15} bash benchmarks/gpu/pretrain_vs_random.sh 2>&1 | grep -v "^+" | grep -v "^{\|^ \|^}"
fi
echo "step ${STEP:-1} seconds: $(( $(date +%s) - START ))"
