"""CPU/CUDA agreement and CUDA throughput of the renderer on a saved scene (rf_render only).

    python benchmarks/gpu_check.py save --out scene.npz          # here: simulate and save a scene
    python benchmarks/gpu_check.py run --scene scene.npz --out gpu.json   # on the GPU machine

The GPU machine has warp but not dm-control, so the scene (room mesh, radar pose, a walking body) is
simulated here and carried as arrays.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rfworld.datasets.atomic import atomic_write_json


def save(out: str, frames: int) -> None:
    from rfworld.rf_render import MaterialTable
    from rfworld.sim import draw_identity, shoebox_room, simulate_walk_episode

    room = shoebox_room("bench", (5.0, 6.0, 2.7))
    table = MaterialTable()
    ids = np.array([table.index(n) for n in room.mesh.material_names], np.int32)
    ep = simulate_walk_episode(room, draw_identity(0, 0), frames / 30.0, 30.0, seed=0)
    person = ep.people[0]
    np.savez_compressed(
        out,
        room_vertices=room.mesh.vertices,
        room_faces=room.mesh.faces,
        room_materials=ids[room.mesh.material_index],
        radar_position=room.radar.position,
        radar_rotation=room.radar.rotation,
        body_vertices=person.vertices,
        body_faces=person.faces,
        body_materials=np.full(len(person.faces), table.index("skin"), np.int32),
    )


def _render(scene, preset: str, device: str, rays: tuple[int, int], frames: int | None = None):
    from rfworld.rf_render import (
        BodySequence,
        RadarPose,
        RenderConfig,
        Renderer,
        TriangleMesh,
        radar_preset,
    )

    radar = radar_preset(preset)
    mesh = TriangleMesh(scene["room_vertices"], scene["room_faces"], scene["room_materials"])
    pose = RadarPose(scene["radar_position"], scene["radar_rotation"])
    cfg = RenderConfig(
        rays_azimuth=rays[0], rays_elevation=rays[1], add_noise=False, frames_per_launch=32
    )
    renderer = Renderer(radar, mesh, pose, cfg, device=device, seed=0)
    verts = scene["body_vertices"][:frames]
    bodies = BodySequence(verts, scene["body_faces"], scene["body_materials"])
    renderer.render(BodySequence(verts[:2], bodies.faces, bodies.material_ids))  # warm-up
    t0 = time.perf_counter()
    maps = renderer.render(bodies)
    return maps, time.perf_counter() - t0, cfg.num_rays


def run(scene_path: str, out: str | None) -> dict:
    import warp as wp

    scene = dict(np.load(scene_path))
    results = {
        "cards": [wp.get_device(d).name for d in wp.get_cuda_devices()]
        if wp.get_cuda_device_count()
        else [],
        "agreement": [],
        "throughput": [],
    }
    for preset, rays in (("lowres", (96, 64)), ("rfpose", (256, 192))):
        cpu, _, _ = _render(scene, preset, "cpu", rays, frames=4)
        gpu, _, _ = _render(scene, preset, "cuda", rays, frames=4)
        for view in ("horizontal", "vertical"):
            a, b = getattr(gpu, view), getattr(cpu, view)
            rel = float(np.linalg.norm(a - b) / np.linalg.norm(b))
            results["agreement"].append({"preset": preset, "view": view, "relative_l2": rel})
    for preset, rays in (("lowres", (96, 64)), ("rfpose", (256, 192)), ("rfpose", (512, 384))):
        _, seconds, n = _render(scene, preset, "cuda", rays)
        frames = len(scene["body_vertices"])
        results["throughput"].append(
            {
                "preset": preset,
                "rays_per_frame": n,
                "frames": frames,
                "seconds": seconds,
                "frame_pairs_per_s": frames / seconds,
                "rays_per_s": frames * n / seconds,
            }
        )
    print(json.dumps(results, indent=1))
    if out:
        atomic_write_json(out, results)
    return results


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("--out", required=True)
    s.add_argument("--frames", type=int, default=64)
    r = sub.add_parser("run")
    r.add_argument("--scene", required=True)
    r.add_argument("--out", default=None)
    a = p.parse_args()
    if a.cmd == "save":
        save(a.out, a.frames)
    else:
        run(a.scene, a.out)


if __name__ == "__main__":
    main()
