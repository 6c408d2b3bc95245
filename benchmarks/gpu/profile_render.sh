# Nsight Compute on one render launch of the saved scene (.benchdata/scene.npz): rfpose (PRESET) at
# RAYS (default 1024x1024+256x256, the render benchmark's budget), LAUNCH frames (16) in one launch, after two
# warm-up renders (compilation, the traces without bodies, allocation), then the floor kernels of
# render.py on the same rays. ncu's SET (default "full"; SECTIONS, e.g. "WarpStateStats Occupancy",
# names sections instead) for the kernels matching KERNELS (a
# regular expression over Warp's kernel names), clocks left alone (--clock-control none), every
# kernel compiled with line information, so the source page ties stalls to the lines of
# rfworld/rf_render/kernels/ and of Warp's headers. VARIANT (default ".") is the directory holding the rfworld
# package. In $OUT: profile.ncu-rep, details.txt (every section of every kernel), and per kernel of
# SOURCE (default trace_paths; its launch SOURCE_SKIP + 1, default the second: the first traces the
# room without bodies) source_<kernel>_sass.csv.xz, the counters per instruction (warp stall
# samples among them), and source_<kernel>_cuda_sass.csv.xz, the same per source line with the
# line's instructions under it. Needs warp in $HOME/site.
export WARP_CACHE_PATH=$HOME/warpcache
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
ncu --version | tail -1
cat > $HOME/profile_render.py <<'PY'
import ctypes, os, sys, time
sys.path[:0] = [os.path.abspath(os.environ.get("VARIANT", ".")), "benchmarks"]
import numpy as np
import warp as wp
wp.config.lineinfo = True  # source-level counters; the code generated is the same
import render
scene = dict(np.load(".benchdata/scene.npz"))
rays = tuple(int(x) for x in os.environ.get("RAYS", "1024x1024+256x256").replace("+", "x").split("x"))
launch = int(os.environ.get("LAUNCH", "16"))
preset = os.environ.get("PRESET", "rfpose")
ren = render._renderer(scene, preset, "cuda", rays, launch)
bodies = render._bodies(scene, launch)
t = time.perf_counter()
for _ in range(2):
    ren.render(bodies)
wp.synchronize()
print("warm-up renders %.1f s" % (time.perf_counter() - t), flush=True)
render._floors(scene, ren, "cuda", launch, ("floor", "paths"))  # compiled before the range
cuda = ctypes.CDLL("libcuda.so.1")
cuda.cuProfilerStart()
ren.render(bodies)
wp.synchronize()
render._floors(scene, ren, "cuda", launch, ("floor", "paths"))
wp.synchronize()
cuda.cuProfilerStop()
print("traced rays per row %.0f" % render._traced_per_row(ren), flush=True)
PY
what="--set ${SET:-full}"
[ -n "$SECTIONS" ] && what=$(printf -- "--section %s " $SECTIONS)
KERNELS=${KERNELS:-trace_paths|bin_listed|flag_rays|_bare_queries|_bare_paths}
# The profiled render launches trace_paths twice (the room without bodies, then the rays its bodies
# change), flag_rays and bin_listed once; then each floor kernel runs 4 times: 12 in all.
t0=$(date +%s)
ncu --clock-control none --profile-from-start off --target-processes all \
  -k "regex:$KERNELS" -c ${COUNT:-12} $what --import-source yes \
  -o $OUT/profile -f python $HOME/profile_render.py 2>&1 | grep -v "^Warp\|^Module" | tail -30
echo "ncu took $(( $(date +%s) - t0 )) s"
ncu --import $OUT/profile.ncu-rep --page details > $OUT/details.txt 2>&1
grep -E "^  [a-z_]|Duration|Registers Per|Achieved Occupancy|Theoretical Occupancy|Local Memory|L1/TEX Hit|L2 Hit|Compute \(SM\) Thr|Memory Thr|Warp Cycles Per Issued|Issued Warp|Eligible Warps" $OUT/details.txt | head -120
for k in ${SOURCE:-trace_paths}; do
  for p in sass cuda,sass; do
    ncu --import $OUT/profile.ncu-rep -k "regex:$k" --launch-skip ${SOURCE_SKIP:-1} -c 1 --page source --csv --print-source $p \
      2>&1 | xz -6 > $OUT/source_${k}_${p/,/_}.csv.xz
    echo "$k $p: $(xz -dc $OUT/source_${k}_${p/,/_}.csv.xz | wc -l) lines"
  done
done
ls -la $OUT
