# Generation and DDP training on one host with several GPUs, in one call after the kit: for each GPU count n of NS
# (default "1 2 4 8", those the host has), generate_dataset of ROOMS x SUBJECTS (default 4 x 8)
# with DURATION s sequences (default 20) on the first n GPUs, one render process per GPU and
# WORKERS simulation processes (default 15), timed after a tiny corpus has compiled the kernels;
# then, on the corpus of the fewest GPUs, torchrun --nproc-per-node n train --method inpaint_tgul
# at one global batch BATCH (default 32, BATCH / n per process) for EPOCHS (default 4), NCCL with
# NVLink multicast off (NCCL_NVLS_ENABLE=0). benchmarks/multi_gpu.py writes $OUT/multi_gpu.json:
# frames/s and clips/s per GPU count, their scaling efficiency, and how far each count's loss
# curve strays from the fewest GPUs'. Runs are kept in RUNS (default $HOME/mg): a finished count is
# not run again, so a call cut short goes on where it stopped. DEVICE=cpu generates on the CPU
# and trains with gloo (CPU_PROCS processes at most, default 2): the script's check where there
# is no GPU.
set -x
export NCCL_NVLS_ENABLE=0
DEV=${DEVICE:-cuda}; R=${RUNS:-$HOME/mg}; mkdir -p $R
if [ $DEV = cuda ]; then
  G=$(nvidia-smi -L | wc -l); CARD=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)
else
  G=${CPU_PROCS:-2}; CARD=cpu
fi
COUNTS=""; for n in ${NS:-1 2 4 8}; do [ $n -le $G ] && COUNTS="$COUNTS $n"; done
echo "$G x $CARD: counts$COUNTS"
GEN="--rooms ${ROOMS:-4} --subjects ${SUBJECTS:-8} --duration ${DURATION:-20} --device $DEV --workers ${WORKERS:-15} --no-progress $GEN_ARGS"
[ -d $R/warm ] || benchmarks/gpu/rf generate_dataset --rooms 2 --subjects 2 --duration 1 --device $DEV --out $R/warm --no-progress 2>&1 | tail -1
for n in $COUNTS; do
  [ -f $R/gen_$n/seconds ] && continue
  rm -rf $R/gen_$n
  S=$(date +%s.%N)
  CUDA_VISIBLE_DEVICES=$(seq -s, 0 $((n - 1))) benchmarks/gpu/rf generate_dataset $GEN --render-workers $n --out $R/gen_$n 2>&1 | tail -2 \
    && [ -f $R/gen_$n/manifest.json ] && awk "BEGIN { print $(date +%s.%N) - $S }" > $R/gen_$n/seconds
done
FIRST=$(echo $COUNTS | cut -d' ' -f1)
# A main guard: on CUDA the tracker's and loaders' processes start by spawn, which imports this.
printf 'import sys\nfrom rfworld.cli import train_main\nif __name__ == "__main__":\n    sys.exit(train_main(sys.argv[1:]))\n' > $R/train.py
for n in $COUNTS; do
  [ -f $R/train_$n/metrics.json ] && continue
  rm -rf $R/train_$n
  CUDA_VISIBLE_DEVICES=$(seq -s, 0 $((n - 1))) python -m torch.distributed.run --standalone --nproc-per-node $n $R/train.py \
    --method inpaint_tgul --data $R/gen_$FIRST --device $DEV --batch-size $(( ${BATCH:-32} / n )) --epochs ${EPOCHS:-4} \
    --width ${WIDTH:-16} --clip-len ${CLIP:-100} --stride ${STRIDE:-50} --num-workers ${NW:-4} --seed 0 --out $R/train_$n --no-progress 2>&1 | tail -2
  cp $R/train_$n/log.jsonl $OUT/train_${n}_log.jsonl 2>/dev/null
done
python benchmarks/multi_gpu.py --runs $R --card "$CARD" --out $OUT/multi_gpu.json
