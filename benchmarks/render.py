"""Renderer throughput: frame pairs/s of a walking person in a shoebox room.

    python benchmarks/render.py --preset lowres --device cpu --frames 64 --out render.json

Also runs as a smoke test in a tiny configuration (tests/test_benchmarks.py).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from rfworld.datasets.atomic import atomic_write_json
from rfworld.pipeline import render_episode
from rfworld.rf_render import MaterialTable, RadarPose, RenderConfig, Renderer, TriangleMesh
from rfworld.rf_render.radar import radar_preset
from rfworld.sim import draw_identity, shoebox_room, simulate_walk_episode


def run(preset: str, device: str, frames: int, rays_azimuth: int, rays_elevation: int) -> dict:
    radar = radar_preset(preset)
    room = shoebox_room("bench", (5.0, 6.0, 2.7))
    table = MaterialTable()
    ids = np.array([table.index(n) for n in room.mesh.material_names], np.int32)
    mesh = TriangleMesh(room.mesh.vertices, room.mesh.faces, ids[room.mesh.material_index])
    cfg = RenderConfig(rays_azimuth=rays_azimuth, rays_elevation=rays_elevation)
    renderer = Renderer(
        radar, mesh, RadarPose(room.radar.position, room.radar.rotation), cfg, table, device=device
    )
    episode = simulate_walk_episode(
        room, draw_identity(0, 0), frames / radar.frame_rate_hz, radar.frame_rate_hz, seed=0
    )
    render_episode(renderer, episode, seed=0)  # warm-up: kernel compilation and allocation
    t0 = time.perf_counter()
    render_episode(renderer, episode, seed=1)
    elapsed = time.perf_counter() - t0
    return {
        "preset": preset,
        "device": device,
        "machine": platform.node(),
        "frames": episode.num_frames,
        "rays_per_frame": cfg.num_rays,
        "room_triangles": int(mesh.faces.shape[0]),
        "body_triangles": int(episode.people[0].faces.shape[0]),
        "seconds": elapsed,
        "frame_pairs_per_s": episode.num_frames / elapsed,
        "rays_per_s": episode.num_frames * cfg.num_rays / elapsed,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="lowres")
    p.add_argument("--device", default="cpu")
    p.add_argument("--frames", type=int, default=64)
    p.add_argument("--rays-azimuth", type=int, default=96)
    p.add_argument("--rays-elevation", type=int, default=64)
    p.add_argument("--out", default=None, help="JSON file to write")
    a = p.parse_args()
    result = run(a.preset, a.device, a.frames, a.rays_azimuth, a.rays_elevation)
    print(json.dumps(result, indent=1))
    if a.out:
        atomic_write_json(a.out, result)


if __name__ == "__main__":
    main()
