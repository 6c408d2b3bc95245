# Pretrain inpaint_tgul on the corpus, then each task (fixed features) from random init and from it,
# at each labelled fraction and seed of SPECS ("FRACTION:EPOCHS:SEED,SEED ...", default "1:10:0"),
# with TASK_ARGS added to the task runs (e.g. "--boxes truth") and PRE_ARGS to pretraining (e.g.
# "--memory-format channels_last"); a run's best.pt (pose: the epoch best
# on the val split) is evaluated where there is one, else its last.pt. PAR task runs share the card
# at a time (default 1). PRE_SEEDS (default "0"): one pretraining run per seed, side by side
# ($R/inpaint_tgul for seed 0, $R/inpaint_tgul_seedN for seed N), each compared with the same
# random-init heads (a task run is named after its checkpoint's directory).
set -x
D=${DATA:-$HOME/c10}; R=${RUNS:-$HOME/runs}; DEV=${DEVICE:-cuda}
COMMON="--data $D --device $DEV --batch-size ${BATCH:-32} --width ${WIDTH:-16} --clip-len ${CLIP:-100} --stride ${STRIDE:-50} --num-workers ${NW:-8} --no-progress"
START=$(date +%s)
pre_dir() { [ $1 = 0 ] && echo $R/inpaint_tgul || echo $R/inpaint_tgul_seed$1; }
if [ "${PHASE:-all}" != pose ]; then
benchmarks/gpu/rf track $D --split test --out $OUT/track_test.json --no-progress 2>&1 | tail -3
echo "track seconds: $(( $(date +%s) - START ))"
for s in ${PRE_SEEDS:-0}; do
  P=$(pre_dir $s); RESUME=""; [ -f $P/last.pt ] && RESUME="--resume"
  benchmarks/gpu/rf train --method inpaint_tgul --out $P --seed $s --epochs ${PRE_EPOCHS:-10} $RESUME $COMMON $PRE_ARGS 2>&1 | tail -3 &
done
wait
echo "pretrain seconds: $(( $(date +%s) - START ))"
cp $R/inpaint_tgul/log.jsonl $R/inpaint_tgul/metrics.json $OUT/ 2>/dev/null
for s in ${PRE_SEEDS:-0}; do cp $(pre_dir $s)/metrics.json $OUT/pretrain_seed${s}_metrics.json 2>/dev/null; done
fi
INITS=random; for s in ${PRE_SEEDS:-0}; do INITS="$INITS $(pre_dir $s)/last.pt"; done
[ "${PHASE:-all}" = pre ] && exit 0
LOCK="flock $R/.tar.lock"; command -v flock > /dev/null || LOCK=""
one_run() {  # TASK FRACTION EPOCHS SEED INIT: train, evaluate, archive, print the figures
  local task=$1 frac=$2 epochs=$3 seed=$4 init=$5 kind I name CK
  [ $init = random ] && { kind=random; I=""; } || { kind=$(basename $(dirname $init)); I="--init $init"; }
  name=${task}_fixed_${kind}_f${frac}_seed${seed}
  [ -f $R/$name/eval.json ] && return
  rm -rf $R/$name
  benchmarks/gpu/rf train --task $task --setting fixed $I --labeled-fraction $frac --seed $seed --out $R/$name --epochs $epochs $COMMON $TASK_ARGS 2>&1 | tail -1
  CK=$R/$name/best.pt; [ -f $CK ] || CK=$R/$name/last.pt
  benchmarks/gpu/rf evaluate --task $task --checkpoint $CK --data $D --split test --device $DEV --out $R/$name/eval.json > /dev/null 2>&1
  # One archive of every task run's evaluation, metrics and step log (a call returns few files).
  (cd $R && $LOCK tar -czf $OUT/task_runs.tgz $(ls -d */eval.json */metrics.json */log.jsonl 2>/dev/null | grep -v '^inpaint_tgul[_seed0-9]*/'))
  python -c "import json; d=json.load(open('$R/$name/eval.json')); print('$name', {k: v for k, v in d['metrics'].items() if not isinstance(v, (list, dict, str))})"
  echo "$name seconds: $(( $(date +%s) - START ))"
}
# PAR runs at a time on the one card (each its own process and feature cache; NW loader workers each).
for task in ${TASKS:-pose}; do
for spec in ${SPECS:-1:10:0}; do
IFS=: read frac epochs seeds <<< "$spec"
for seed in ${seeds//,/ }; do
for init in $INITS; do
  while [ "$(jobs -rp | wc -l)" -ge "${PAR:-1}" ]; do wait -n; done
  one_run $task $frac $epochs $seed $init &
done
done
done
done
wait
benchmarks/gpu/rf report $R 2>&1 | tail -1; cp $R/report*.md $R/report*.png $OUT/ 2>/dev/null; true
