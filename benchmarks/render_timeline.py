"""Where a CUDA render's wall time goes: the device's timeline of one ``Renderer.render``.

    python benchmarks/render_timeline.py --scene scene.npz --rays 1024x768+256x256 --out t.json

PyTorch's profiler (CUPTI) records every kernel, copy and memset the process runs on the card,
Warp's included, with start and end times. From them: the wall time [ms] of the render, the time
the card is busy (the union of those intervals), the idle time between them, each op's total, and
the longest idle gaps with the ops on either side, so the host's share of a frame is measured
rather than inferred from the kernels' sum.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import warp as wp
from torch.profiler import ProfilerActivity, profile

DEVICE_KINDS = ("kernel", "gpu_memcpy", "gpu_memset")


def device_ops(events: list[dict]) -> list[tuple[float, float, str]]:
    """(start, end [us], name) of the device's ops in a Chrome trace's events, by start."""
    ops = [
        (float(e["ts"]), float(e["ts"]) + float(e.get("dur", 0.0)), str(e.get("name", "?")))
        for e in events
        if e.get("ph") == "X" and e.get("cat") in DEVICE_KINDS
    ]
    return sorted(ops)


def timeline_summary(ops: list[tuple[float, float, str]], gaps: int = 12) -> dict:
    """Busy time (the union of the ops' intervals), the idle gaps between them and each op's
    total [ms] over the span from the first op's start to the last op's end."""
    if not ops:
        raise ValueError("no device ops in the trace")
    busy, idle, end, last = 0.0, [], ops[0][0], ops[0][2]
    totals: dict[str, float] = {}
    for start, stop, name in ops:
        totals[name] = totals.get(name, 0.0) + (stop - start) / 1e3
        if start > end:
            idle.append(((start - end) / 1e3, last, name))
        busy += max(stop, end) - max(start, end)
        if stop > end:
            end, last = stop, name
    span = (end - ops[0][0]) / 1e3
    idle.sort(reverse=True)
    return {
        "span_ms": span,
        "busy_ms": busy / 1e3,
        "idle_ms": span - busy / 1e3,
        "idle_gaps": len(idle),
        "longest_gaps": [{"ms": g, "after": a, "before": b} for g, a, b in idle[:gaps]],
        "op_ms": dict(sorted(totals.items(), key=lambda kv: -kv[1])),
    }


def run(args) -> dict:
    from render import _bodies, _renderer  # this script's folder, benchmarks/, is on the path

    scene = dict(np.load(args.scene))
    rays = tuple(int(x) for x in args.rays.replace("+", "x").split("x"))
    renderer = _renderer(scene, args.preset, "cuda", rays, args.launch)
    renderer.render(_bodies(scene, args.launch))  # compilation and allocation
    bodies = _bodies(scene, args.frames)
    torch.cuda.init()
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        wp.synchronize_device("cuda")
        t0 = time.perf_counter()
        renderer.render(bodies)
        wp.synchronize_device("cuda")
        wall = time.perf_counter() - t0
    path = args.out + ".trace.json"
    prof.export_chrome_trace(path)
    with open(path) as f:
        events = json.load(f)["traceEvents"]
    summary = timeline_summary(device_ops(events))
    out = {
        "preset": args.preset,
        "rays": args.rays,
        "frames": args.frames,
        "frames_per_launch": args.launch,
        "card": torch.cuda.get_device_name(0),
        "warp": wp.config.version,
        "wall_ms": 1e3 * wall,
        "ms_per_frame": 1e3 * wall / args.frames,
        "busy_ms_per_frame": summary["busy_ms"] / args.frames,
        "idle_ms_per_frame": summary["idle_ms"] / args.frames,
        **summary,
    }
    with open(args.out, "w") as f:
        json.dump(out, f, indent=1)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=".benchdata/scene.npz")
    p.add_argument("--preset", default="rfpose")
    p.add_argument("--rays", default="1024x768+256x256")
    p.add_argument("--frames", type=int, default=64)
    p.add_argument("--launch", type=int, default=16)
    p.add_argument("--out", default="render_timeline.json")
    out = run(p.parse_args())
    keep = ("card", "ms_per_frame", "busy_ms_per_frame", "idle_ms_per_frame", "idle_gaps")
    print({k: out[k] for k in keep})
    print("longest gaps:", out["longest_gaps"][:6])
    print("ops [ms]:", {k: round(v, 3) for k, v in list(out["op_ms"].items())[:10]})


if __name__ == "__main__":
    main()
