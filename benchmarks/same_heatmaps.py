"""Are two rfworld packages' heatmaps the same bit for bit? For a change that should not move them.

    python benchmarks/same_heatmaps.py --reference .ab/old --out same.json

Renders the saved scene (``render.py save``) with the package in ``--package`` (default: the
current directory, the working tree) and with the one in ``--reference`` (each a directory holding
an ``rfworld`` package, e.g. from ``git archive COMMIT rfworld``), each in its own process, on the
CPU (where Warp's kernels are deterministic): presets
lowres, rfpose and ti77, 1, 2 and 3 bounces, binned synthesis (and exact at 2 bounces), with body
rays where the preset's budget has them, noise on and a fixed seed. Per case: whether both
heatmaps and the tracer's query counts are identical, else the largest difference relative to
the map's peak. Exit status 1 if any case differs.
"""

from __future__ import annotations

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

# (preset, rays): the field of view's AZ x EL, then the bodies' box's.
CASES = (("lowres", (96, 64)), ("rfpose", (128, 96, 64, 64)), ("ti77", (96, 64, 32, 32)))

_RENDER = r"""
import pickle, sys
import numpy as np
sys.path[:0] = [sys.argv[1], sys.argv[2]]  # the package, then benchmarks/ (render.py)
import render
scene = dict(np.load(sys.argv[3]))
cases = pickle.loads(bytes.fromhex(sys.argv[4]))
bodies = render._bodies(scene, 2)
out = {}
for preset, rays, bounces, synthesis in cases:
    r = render._renderer(scene, preset, "cpu", rays, 2, add_noise=True, synthesis=synthesis,
                         bounces=bounces)
    maps = r.render(bodies, seed=3)
    queries = r.last_launch_queries() if hasattr(r, "last_launch_queries") else None
    out[preset, bounces, synthesis] = (maps.horizontal, maps.vertical, queries)
with open(sys.argv[5], "wb") as f:
    pickle.dump(out, f)
"""


def cases() -> list[tuple[str, tuple[int, ...], int, str]]:
    """(preset, rays, bounces, synthesis) of every comparison."""
    out = []
    for preset, rays in CASES:
        for bounces in (1, 2, 3):
            out.append((preset, rays, bounces, "binned"))
            if bounces == 2:
                out.append((preset, rays, bounces, "exact"))
    return out


def _render(package: Path, scene: str, todo: list, path: Path) -> dict:
    bench = str(Path(__file__).resolve().parent)
    args = [str(package.resolve()), bench, scene, pickle.dumps(todo).hex(), str(path)]
    subprocess.run([sys.executable, "-c", _RENDER, *args], check=True, stderr=subprocess.DEVNULL)
    with open(path, "rb") as f:
        return pickle.load(f)


def compare(reference: dict, new: dict) -> list[dict]:
    """Per case: identical maps and query counts, or the largest difference / the peak."""
    rows = []
    for key, (rh, rv, rq) in reference.items():
        nh, nv, nq = new[key]
        maps = np.array_equal(rh, nh) and np.array_equal(rv, nv)
        peak = max(np.abs(rh).max(), np.abs(rv).max())
        diff = max(np.abs(rh - nh).max(), np.abs(rv - nv).max()) / peak
        queries = rq is None or nq is None or np.array_equal(rq, nq)
        preset, bounces, synthesis = key
        rows.append(
            {
                "preset": preset,
                "bounces": bounces,
                "synthesis": synthesis,
                "identical": bool(maps),
                "max_difference_over_peak": float(diff),
                "queries_identical": bool(queries),
                "queries_compared": rq is not None and nq is not None,
            }
        )
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--reference", required=True, help="directory holding the other rfworld")
    p.add_argument("--package", default=".", help="directory holding the rfworld to check")
    p.add_argument("--scene", default=".benchdata/scene.npz", help="render.py save's scene")
    p.add_argument("--out", help="JSON of every case")
    args = p.parse_args()
    ref, new = Path(args.reference), Path(args.package)
    for flag, pkg in (("--reference", ref), ("--package", new)):
        if not (pkg / "rfworld" / "__init__.py").is_file():
            p.error(f"{flag} {pkg}: no rfworld package in it (git archive COMMIT rfworld)")
    if not os.path.isfile(args.scene):
        p.error(f"--scene {args.scene}: no such file (python benchmarks/render.py save --out F)")
    todo = cases()
    with tempfile.TemporaryDirectory() as tmp:
        a = _render(ref, args.scene, todo, Path(tmp) / "ref.pkl")
        b = _render(new, args.scene, todo, Path(tmp) / "new.pkl")
    rows = compare(a, b)
    for r in rows:
        same = "identical" if r["identical"] else f"DIFFER {r['max_difference_over_peak']:.3g}"
        q = "queries same" if r["queries_identical"] else "QUERIES DIFFER"
        print(r["preset"], r["bounces"], r["synthesis"], same, q)
    bad = sum(not (r["identical"] and r["queries_identical"]) for r in rows)
    print(f"{len(rows)} cases, {bad} differ")
    if args.out:
        from rfworld.datasets.atomic import atomic_write_json

        atomic_write_json(args.out, {"reference": str(ref), "package": str(new), "cases": rows})
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
