# A/B of renderer variants on one card in one call: VARIANTS="name=dir ..." (dir holds an rfworld
# package; "." is the working tree; "dir@CONSTRUCTOR[/LEAF]" builds every mesh's BVH so, e.g.
# "lbvh=.@lbvh sah=.@sah sah2=.@sah/2 cubql=.@cubql"; a "+unfused" tail compiles the tracer without
# fused multiply-adds, RenderConfig(fused_math=False) (the default), and a "+fused"
# tail with them, e.g. "sahf=.@sah+fused"; a "+bdN" tail launches
# the tracer's kernels in blocks of N threads instead of Warp's 256 (1024 for trace_paths, its
# launch bounds, so N <= 1024 unless "+lb" changes them),
# e.g. "bd128=.+bd128";
# "@CONSTRUCTOR" without LEAF takes Warp's default leaf size (4 for SAH; the renderer's is 1); a
# "+full" tail traces every ray of every frame, RenderConfig(reuse_static=False), e.g. "full=.+full"; a
# "+perray" tail traces the rays traced again a thread per ray, RenderConfig(trace_steps="ray");
# "+lbT/B" compiles
# trace_paths with CUDA launch bounds instead of its own (1024, 1) (T threads per block, at least B
# blocks per SM: at most 65536 / (T B) registers) and launches it in blocks of T, "+nogs" without
# Warp's grid-stride loop (the default), "+gs" with it (the default before), "+nogsall" every kernel of
# the tracer's module without it,
# "+smem" with ptxas's register spills in shared memory, the "+lb" tail last, e.g.
# "lb2=.+nogs+lb256/2"), each timed with
# the same scene, presets (PRESETS) and rays
# (RAYS, AZxEL or AZxEL+BAZxBEL with body rays), with Warp's per-kernel breakdown; JSON per variant in $OUT. Needs warp in
# $HOME/site (the wheels' third call). DEVICE (default cuda) and FRAMES (64) for a try elsewhere;
# REPEATS (5) renders per variant, their median reported with the slowest and fastest.
# First every variant's kernels compile side by side, each in its own process (a tiny render;
# Warp's kernel cache is safe to share), so the card waits for one compile instead of one per
# variant; COMPILE_FIRST=0 compiles each as its timing starts instead.
export WARP_CACHE_PATH=$HOME/warpcache
nvidia-smi --query-gpu=name --format=csv,noheader
variant() {  # variant NAME=DIR[TAILS] MODE: MODE "compile" (a tiny render) or "time"
  v=$1; mode=$2
  name=${v%%=*}; dir=${v#*=}; bvh=""; fused=1; block=0; full=0; kopts=""; allnogs=0
  case $dir in *+nogsall*) allnogs=1; dir=${dir/+nogsall/};; esac
  case $dir in *+smem*) kopts="$kopts smem"; dir=${dir/+smem/};; esac
  case $dir in *+nogs*) kopts="$kopts nogs"; dir=${dir/+nogs/};; esac
  case $dir in *+gs*) kopts="$kopts gs"; dir=${dir/+gs/};; esac
  case $dir in *+lb*) lb=${dir##*+lb}; kopts="$kopts lb$lb"; dir=${dir%+lb*};; esac
  case $dir in *+perray) full=4; dir=${dir%+perray};; esac
  case $dir in *+full) full=1; dir=${dir%+full};; esac
  case $dir in *+bd*) block=${dir##*+bd}; dir=${dir%+bd*};; esac
  case $dir in *+unfused) fused=0; dir=${dir%+unfused};; esac
  case $dir in *+fused) fused=2; dir=${dir%+fused};; esac
  case $dir in *@*) bvh=${dir#*@}; dir=${dir%%@*};; esac
  PYTHONPATH=$HOME/site python - "$name" "$dir" "$bvh" "$fused" "$block" "$full" "$kopts" "$mode" "$allnogs" <<'PY' 2>&1 | grep -v "^Warp\|^Module"
import json, os, sys
sys.path[:0] = [os.path.abspath(sys.argv[2]), "benchmarks"]  # ahead of the working directory
import numpy as np
import render
try:  # the kernel modules (an older package: its one tracer module)
    from rfworld.rf_render.kernels import KERNEL_MODULES, geometry
except ImportError:
    from rfworld.rf_render import tracer as geometry
    KERNEL_MODULES = (geometry,)
name = sys.argv[1]
if sys.argv[3]:  # "CONSTRUCTOR" or "CONSTRUCTOR/LEAF": the BVH of every mesh
    ctor, _, leaf = sys.argv[3].partition("/")
    geometry.BVH_LEAF_SIZE = int(leaf) if leaf else None
    if hasattr(geometry, "BVH_CONSTRUCTORS"):  # a RenderConfig field
        render.RENDER_OPTIONS["bvh_constructor"] = ctor
    else:  # an older package: its module's switch (the floors' meshes too)
        geometry.BVH_CONSTRUCTOR = ctor
if sys.argv[4] == "0":  # what RenderConfig(fused_math=False) sets (an older package: by hand)
    import warp as wp
    for module in KERNEL_MODULES:
        wp.set_module_options({"fuse_fp": False}, module=module)
    render.RENDER_OPTIONS["fused_math"] = False
if sys.argv[4] == "2":
    render.RENDER_OPTIONS["fused_math"] = True
if sys.argv[6] == "1":  # every ray of every frame
    render.RENDER_OPTIONS["reuse_static"] = False
if sys.argv[6] == "4":  # the rays traced again a thread per ray
    if hasattr(render.RenderConfig(), "trace_steps"):
        render.RENDER_OPTIONS["trace_steps"] = "ray"
    else:  # an older package: its module's switch
        from rfworld.rf_render import renderer
        renderer.TRACE_STEPS = "ray"
import kernel_resources  # trace_paths' own CUDA options ("nogs lb256/2"), before it compiles
if sys.argv[5] != "0":  # threads per block of the tracer's kernels (wp.launch's block_dim)
    kernel_resources.launch_in_blocks(int(sys.argv[5]))
kernel_resources.apply_trace_options(sys.argv[7])
if sys.argv[9] == "1":  # every kernel of the tracer's modules without the grid-stride loop
    import warp as wp
    for module in KERNEL_MODULES:
        wp.set_module_options({"default_grid_stride": False}, module=module)
scene = dict(np.load(".benchdata/scene.npz"))
DEV = os.environ.get("DEVICE", "cuda")
if sys.argv[8] == "compile":  # every kernel a render launches, on a tiny one (the cache keeps them)
    import time
    t = time.perf_counter()
    for preset in os.environ.get("PRESETS", "rfpose lowres").split():
        render._renderer(scene, preset, DEV, (32, 24, 8, 8), 2).render(render._bodies(scene, 2))
    print(name, "compiled in %.1f s" % (time.perf_counter() - t), flush=True)
    sys.exit(0)
rays = tuple(int(x) for x in os.environ.get("RAYS", "1024x1024").replace("+", "x").split("x"))
launch = int(os.environ.get("LAUNCH", "16"))
FRAMES = int(os.environ.get("FRAMES", "64"))
REPEATS = int(os.environ.get("REPEATS", "5"))
out = []
for preset in os.environ.get("PRESETS", "rfpose lowres").split():
    m = render.measure(scene, preset, DEV, rays, FRAMES, launch, REPEATS)  # a median of REPEATS
    k = render.kernel_breakdown(scene, preset, DEV, rays, FRAMES, launch)
    top = {n: round(t, 4) for n, t in list(k["ms_per_frame"].items())[:4]}
    print(name, os.path.dirname(render.__file__), sys.modules["rfworld"].__file__)
    print(name, preset, m["rays_per_frame"], "frame pairs/s %.1f (%.1f-%.1f)" % (m["frame_pairs_per_s"], *m["frame_pairs_per_s_range"]),
          "floor ms %.4f ratio %.1f" % (m["floor_ms_per_frame"], m["ratio_to_floor"]), top,
          "queries/ray %.2f, trace per query %.2fx the floor's, %.2fx the two-bounce floor's"
          " (%.2f queries/ray, %.3f ms)" % (k["closest_hits_per_ray"],
          k["trace_ratio_to_floor_per_query"], k.get("trace_ratio_to_two_bounce_floor_per_query",
          float("nan")), k.get("two_bounce_floor_queries_per_ray", float("nan")),
          k.get("two_bounce_floor_ms_per_frame", float("nan"))),
          "traced rays/frame %.0f" % m.get("traced_rays_per_frame", float("nan")),
          "sequences %.0f" % m.get("traced_sequences_per_frame", float("nan")), flush=True)
    out.append({"variant": name, "measure": m, "kernels": k})
json.dump(out, open(os.path.join(os.environ["OUT"], f"render_{name}.json"), "w"), indent=1)
PY
}
if [ "${COMPILE_FIRST:-1}" = 1 ]; then
  for v in ${VARIANTS:-new=.}; do variant "$v" compile & done
  wait
fi
for v in ${VARIANTS:-new=.}; do variant "$v" time; done
