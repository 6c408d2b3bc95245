# Generation with the kernel cache already warm: a tiny corpus first (compiles the Warp kernels on
# this machine), then the 10 x 30 corpus, with GPU utilisation sampled each second.
export PYTHONPATH=$PWD:$HOME/site WARP_CACHE_PATH=$HOME/warpcache
S=$(date +%s)
benchmarks/gpu/rf generate_dataset --rooms 1 --subjects 2 --duration 2 --out $HOME/tiny --device cuda --no-progress > /dev/null 2>&1
echo "tiny corpus (cold kernel cache) seconds: $(( $(date +%s) - S ))" | tee $OUT/times.txt
nvidia-smi --query-gpu=timestamp,utilization.gpu,memory.used --format=csv,noheader,nounits -l 1 > $OUT/gpu_util_warm.csv &
SMI=$!
S=$(date +%s)
benchmarks/gpu/rf generate_dataset --rooms 10 --subjects 30 --out $HOME/c10w --device cuda --workers ${WORKERS:-15} ${GEN_ARGS} --no-progress 2>&1 | tail -2
echo "10 x 30 corpus (warm kernel cache) seconds: $(( $(date +%s) - S ))" | tee -a $OUT/times.txt
kill $SMI
