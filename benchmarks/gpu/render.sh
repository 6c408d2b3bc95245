# Render benchmark on the GPU (needs PYTHONPATH with warp). PRESETS, RAYS and ROOMS choose the timed
# runs (with kernel breakdown, CPU/CUDA agreement and determinism); CONVERGE (ray budgets, "" to skip)
# and REPEATS the ray convergence on the card (fresh jitter-seed pairs per budget); FRAMES (64) per
# timed render and TIMING_REPEATS (5) renders per budget, their median reported.
set -x
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader; nproc; python -V
python -c "import warp, mujoco, dm_control, matplotlib, tqdm, trimesh, mcap, h5py, torch, torchvision; print('imports ok', warp.__version__, torch.__version__)"
python benchmarks/render.py run --scene .benchdata/scene.npz --device cuda --presets ${PRESETS:-lowres rfpose ti77} --rays ${RAYS:-96x64 512x384 1024x1024} --frames ${FRAMES:-64} --repeats ${TIMING_REPEATS:-5} --launch 16 --rooms ${ROOMS:-4} --room-frames 4 --out $OUT/render_h100.json 2>&1 | tail -40
# Ray convergence on the card: by default 786k to 12.6M rays, 8 fresh jitter-seed pairs each.
CONVERGE=${CONVERGE-1024x768 1448x1086 2048x1536 2896x2172 4096x3072}
[ -n "$CONVERGE" ] && python benchmarks/render.py converge --scene .benchdata/scene.npz --device cuda --rays $CONVERGE --repeats ${REPEATS:-8} --out $OUT/render_convergence_cuda.json 2>&1 | tail -5
true
