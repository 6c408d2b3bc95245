# Render benchmark on the GPU (needs PYTHONPATH with warp).
set -x
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader; nproc; python -V
python -c "import warp, mujoco, dm_control, matplotlib, tqdm, trimesh, mcap, h5py, torch, torchvision; print('imports ok', warp.__version__, torch.__version__)"
python benchmarks/render.py run --scene .benchdata/scene.npz --device cuda --presets lowres rfpose ti77 --rays 96x64 512x384 1024x1024 --frames 64 --launch 16 --rooms 4 --room-frames 4 --out $OUT/render_h100.json 2>&1 | tail -40
# Ray convergence on the card: budgets from 786k to 12.6M rays, 8 fresh jitter-seed pairs each.
python benchmarks/render.py converge --scene .benchdata/scene.npz --device cuda --rays 1024x768 1448x1086 2048x1536 2896x2172 4096x3072 --repeats 8 --out $OUT/render_convergence_cuda.json 2>&1 | tail -5
