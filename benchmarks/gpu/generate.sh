# The default 10 x 30 corpus on one GPU, timed; then validation and size.
set -x
START=$(date +%s)
benchmarks/gpu/rf generate_dataset --rooms ${ROOMS:-10} --subjects ${SUBJECTS:-30} --out $HOME/c10 --device ${DEVICE:-cuda} --workers ${WORKERS:-15} ${GEN_ARGS} 2>&1 | tr '\r' '\n' | tail -25
echo "generate seconds: $(( $(date +%s) - START ))"
benchmarks/gpu/rf validate_dataset $HOME/c10 2>&1 | tail -5
du -sh $HOME/c10; ls $HOME/c10 | head; cp $HOME/c10/manifest.json $HOME/c10/README.md $OUT/ 2>/dev/null; true
