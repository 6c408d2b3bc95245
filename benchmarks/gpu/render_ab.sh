# A/B of renderer variants on one card in one call: VARIANTS="name=dir ..." (dir holds an rfworld
# package; "." is the working tree), each timed with the same scene, presets (PRESETS) and rays
# (RAYS, AZxEL), with Warp's per-kernel breakdown; JSON per variant in $OUT. Needs warp in
# $HOME/site (the wheels' third call).
export WARP_CACHE_PATH=$HOME/warpcache
nvidia-smi --query-gpu=name --format=csv,noheader
for v in ${VARIANTS:-new=.}; do
  name=${v%%=*}; dir=${v#*=}
  PYTHONPATH=$HOME/site python - "$name" "$dir" <<'PY' 2>&1 | grep -v "^Warp\|^Module"
import json, os, sys
sys.path[:0] = [os.path.abspath(sys.argv[2]), "benchmarks"]  # ahead of the working directory
import numpy as np
import render
name = sys.argv[1]
scene = dict(np.load(".benchdata/scene.npz"))
rays = tuple(int(x) for x in os.environ.get("RAYS", "1024x1024").split("x"))
launch = int(os.environ.get("LAUNCH", "16"))
out = []
for preset in os.environ.get("PRESETS", "rfpose lowres").split():
    m = render.measure(scene, preset, "cuda", rays, 64, launch)
    k = render.kernel_breakdown(scene, preset, "cuda", rays, 64, launch)
    top = {n: round(t, 4) for n, t in list(k["ms_per_frame"].items())[:4]}
    print(name, os.path.dirname(render.__file__), sys.modules["rfworld"].__file__)
    print(name, preset, m["rays_per_frame"], "frame pairs/s %.1f" % m["frame_pairs_per_s"],
          "floor ms %.4f ratio %.1f" % (m["floor_ms_per_frame"], m["ratio_to_floor"]), top, flush=True)
    out.append({"variant": name, "measure": m, "kernels": k})
json.dump(out, open(os.path.join(os.environ["OUT"], f"render_{name}.json"), "w"), indent=1)
PY
done
