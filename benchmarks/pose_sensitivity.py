"""How much a person's heatmap changes with their heading or an arm, against a 5 cm step of the whole
body: does the radar see the pose at all?

    python benchmarks/pose_sensitivity.py --presets lowres rfpose ti77 --out pose_sensitivity.json

A person (1.75 m, arms at the sides) stands 3.5 m into a 5 x 6 m shoebox; each variant (the body
stepped 5 cm sideways, turned by 90 or 180 deg, the right arm held out) is rendered without noise
with the room's empty frame subtracted, and compared with the base pose as the rms change [dB] over
the pixels within 20 dB of the person's peak. A pose change that moves the map less than the 5 cm
step is hard to learn, because every walking frame steps further than that.
"""

from __future__ import annotations

import argparse
import json
import platform

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.pipeline import room_geometry
from rfworld.rf_render import BodySequence, MaterialTable, RenderConfig, Renderer, radar_preset
from rfworld.sim import Humanoid, shoebox_room

ARMS_DOWN = {"lhumerusrz": 1.35, "rhumerusrz": -1.35}
"""Both arms at the sides (shoulder angles [rad], motion notes)."""


def _variants(body: Humanoid, xy: np.ndarray) -> dict[str, np.ndarray]:
    """Vertices [V, 3] [m] of the base pose and of each variant."""
    return {
        "base": body.pose(xy, 0.0, ARMS_DOWN).vertices,
        "shift_5cm": body.pose(xy + [0.05, 0.0], 0.0, ARMS_DOWN).vertices,
        "heading_90deg": body.pose(xy, np.pi / 2, ARMS_DOWN).vertices,
        "heading_180deg": body.pose(xy, np.pi, ARMS_DOWN).vertices,
        "right_arm_out": body.pose(xy, 0.0, {**ARMS_DOWN, "rhumerusrz": 0.0}).vertices,
    }


def measure(preset: str, rays: tuple[int, int]) -> dict:
    """{view: {variant: rms dB change}} for one preset."""
    table = MaterialTable()
    mesh, pose = room_geometry(shoebox_room("sensitivity", radar_height_m=1.2), table)
    config = RenderConfig(*rays, add_noise=False)
    renderer = Renderer(radar_preset(preset), mesh, pose, config, table, "cpu", seed=1)
    body = Humanoid(1.75)
    variants = _variants(body, np.array([2.5, 3.5]))
    skin = np.full(len(body.faces), table.index("skin"), np.int32)
    frames = np.stack(list(variants.values())).astype(np.float32)
    maps = renderer.render(BodySequence(frames, body.faces, skin), seed=1)
    empty = renderer.render(None, num_frames=1)
    out: dict = {"preset": preset, "rays": list(rays)}
    for view in ("horizontal", "vertical"):
        person = np.abs(getattr(maps, view) - getattr(empty, view))  # [variants, ...] [W]
        base = person[0]
        near = base > base.max() * 0.01
        out[view] = {
            name: float(
                np.sqrt(np.mean((10 * np.log10((person[k][near] + 1e-30) / base[near])) ** 2))
            )
            for k, name in enumerate(variants)
            if k > 0
        }
    return out


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--presets", nargs="+", default=["lowres", "rfpose", "ti77"])
    p.add_argument("--rays", default="256x192", help="primary rays AZxEL")
    p.add_argument("--out", default=None, help="JSON file to write")
    a = p.parse_args(argv)
    rays = tuple(int(x) for x in a.rays.split("x"))
    result = {"machine": platform.node(), "results": [measure(q, rays) for q in a.presets]}
    for r in result["results"]:
        print(json.dumps(r))
    if a.out:
        atomic_write_json(a.out, result)
    return result


if __name__ == "__main__":
    main()
