"""Renderer throughput against its floor, on CPU or CUDA, from a scene saved as arrays.

    python benchmarks/render.py save --out scene.npz                  # simulate a scene (needs sim)
    python benchmarks/render.py run --scene scene.npz --device cuda --out render.json
    python benchmarks/render.py run --device cpu --out render.json     # simulates the scene itself

A ray budget is AZxEL primary rays over the field of view, or AZxEL+BAZxBEL with BAZ x BEL more
over the bodies' angular box (``RenderConfig.body_rays_*``). For each preset and ray budget: frame
pairs/s of ``Renderer.render`` (trace, IF synthesis, range
FFT and beamforming) and of ``Renderer.if_samples`` (trace and synthesis only), rays/s, and the floor
measured in the same run on the same device: a bare kernel that casts the same primary rays at the
same room and body meshes with ``mesh_query_ray`` (closest hit, nothing else). The kernel
breakdown also times the two-bounce floor: the same rays through the tracer's query pattern at K = 2
(first hit, mirror ray, crossing, next hits, visibility rays) with no physics, which prices the
incoherent secondary rays on their own. Then time per frame
against rays per frame and against body triangles (the body mesh subdivided), and, where CUDA is
present, CPU/CUDA agreement of the heatmaps. ``--rooms N`` also times N sequences in N rooms (turned
and shifted copies of the scene) rendered through shared launches (``Renderer.render_jobs``)
against the same sequences rendered one after another. The GPU machine has warp but not
dm-control, so the scene is simulated here and carried there as arrays.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np
import warp as wp

from rfworld.datasets.atomic import atomic_write_json
from rfworld.rf_render import (
    BodySequence,
    MaterialTable,
    RadarPose,
    RenderConfig,
    Renderer,
    RenderJob,
    TriangleMesh,
    radar_preset,
    ray_directions,
)
from rfworld.rf_render.renderer import check_device

try:  # the tracer's kernels by concern
    from rfworld.rf_render.kernels import geometry
    from rfworld.rf_render.kernels.paths import Tracing, body_ray
    from rfworld.rf_render.kernels.queries import meets_parts
except ImportError:  # a package from before they were split (gpu/render_ab.sh renders old commits)
    from rfworld.rf_render import tracer as geometry

    Tracing, body_ray, meets_parts = geometry.Tracing, geometry.body_ray, geometry._meets_parts
Scene, build_mesh = geometry.Scene, geometry.build_mesh

# The floor kernels compiled as the tracer's are (forward only, one thread per item, without Warp's
# grid-stride loop), so the ratio sets like against like.
wp.set_module_options({"enable_backward": False, "default_grid_stride": False})


def save(out: str, frames: int) -> None:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out, **_simulate(frames))


def _simulate(frames: int) -> dict:
    from rfworld.pipeline import room_geometry
    from rfworld.sim import draw_identity, shoebox_room, simulate_walk_episode

    room = shoebox_room("bench", (5.0, 6.0, 2.7))
    table = MaterialTable()
    mesh, pose = room_geometry(room, table)
    ep = simulate_walk_episode(room, draw_identity(0, 0), frames / 30.0, 30.0, seed=0)
    person = ep.people[0]
    return dict(
        room_vertices=mesh.vertices,
        room_faces=mesh.faces,
        room_materials=mesh.material_ids,
        radar_position=pose.position,
        radar_rotation=pose.rotation,
        body_vertices=person.vertices,
        body_faces=person.faces,
        body_materials=np.full(len(person.faces), table.index("skin"), np.int32),
    )


@wp.kernel
def _bare_queries(
    room: wp.uint64,
    bodies: wp.array(dtype=wp.uint64),
    origin: wp.vec3,
    directions: wp.array(dtype=wp.vec3),
    max_t: float,
    hit_t: wp.array2d(dtype=float),
):
    """The floor: one closest-hit query per primary ray against the room, then the row's body."""
    row, r = wp.tid()
    d = directions[r]
    t = max_t
    q = wp.mesh_query_ray(room, origin, d, t)
    if q.result:
        t = q.t
    qb = wp.mesh_query_ray(bodies[row], origin, d, t)
    if qb.result:
        t = qb.t
    hit_t[row, r] = t


@wp.func
def _bare_hit(room: wp.uint64, body: wp.uint64, start: wp.vec3, d: wp.vec3, max_t: float):
    """(unit normal facing ``d``'s start, t [m]) of the nearest hit in the room or on the body;
    t < 0 where nothing is hit."""
    out = wp.vec4(0.0, 0.0, 0.0, -1.0)
    t = max_t
    q = wp.mesh_query_ray(room, start, d, t)
    if q.result:
        t = q.t
        out = wp.vec4(q.normal[0], q.normal[1], q.normal[2], t)
    qb = wp.mesh_query_ray(body, start, d, t)
    if qb.result:
        out = wp.vec4(qb.normal[0], qb.normal[1], qb.normal[2], qb.t)
    n = wp.normalize(wp.vec3(out[0], out[1], out[2]))
    if wp.dot(n, d) > 0.0:
        n = -n
    return wp.vec4(n[0], n[1], n[2], out[3])


@wp.func
def _bare_seen(room: wp.uint64, body: wp.uint64, p: wp.vec3, n: wp.vec3, origin: wp.vec3):
    """1 where the origin is in sight of ``p`` (one visibility query), else 0."""
    to = origin - p
    r = wp.length(to)
    h = _bare_hit(room, body, p + n * 1.0e-4, to / r, r)
    return wp.where(h[3] < 0.0, 1.0, 0.0)


@wp.func
def _bare_path(room: wp.uint64, body: wp.uint64, origin: wp.vec3, d: wp.vec3, max_t: float):
    """The two-bounce floor's queries for the primary ray along ``d``: its first hit, then a mirror
    ray to the second hit and a visibility ray from it back to the origin, and a ray straight
    through to the first solid's exit face, on to the next hit and back to the origin: up to six
    closest-hit queries (the tracer skips the crossing at opaque faces). Returns the visibility
    rays that saw the origin and the queries made."""
    made = wp.int32(1)
    total = wp.float32(0.0)
    h = _bare_hit(room, body, origin, d, max_t)
    if h[3] >= 0.0:
        n = wp.vec3(h[0], h[1], h[2])
        p = origin + d * h[3]
        m = d - n * (2.0 * wp.dot(d, n))  # reflect, then look back from the second hit
        h2 = _bare_hit(room, body, p + n * 1.0e-4, m, max_t)
        made += 1
        if h2[3] >= 0.0:
            n2 = wp.vec3(h2[0], h2[1], h2[2])
            total += _bare_seen(room, body, p + n * 1.0e-4 + m * h2[3], n2, origin)
            made += 1
        x = _bare_hit(room, body, p + d * 1.0e-4, d, max_t)  # through the solid to its exit
        made += 1
        if x[3] >= 0.0:
            s = p + d * (x[3] + 2.0e-4)
            h3 = _bare_hit(room, body, s, d, max_t)
            made += 1
            if h3[3] >= 0.0:
                n3 = wp.vec3(h3[0], h3[1], h3[2])
                total += _bare_seen(room, body, s + d * h3[3], n3, origin)
                made += 1
    return total, made


@wp.kernel
def _bare_paths(
    room: wp.uint64,
    bodies: wp.array(dtype=wp.uint64),
    origin: wp.vec3,
    directions: wp.array(dtype=wp.vec3),
    max_t: float,
    seen: wp.array2d(dtype=float),
    queries: wp.array2d(dtype=int),
):
    """The two-bounce floor: the tracer's query pattern at K = 2 with nothing else
    (:func:`_bare_path`), for primary ray r of row ``row``."""
    row, r = wp.tid()
    total, made = _bare_path(room, bodies[row], origin, directions[r], max_t)
    seen[row, r] = total
    queries[row, r] = made


@wp.kernel
def _bare_listed(
    scene: Scene,
    t: Tracing,
    items: wp.array(dtype=wp.vec3i),
    paths: int,
    seen: wp.array(dtype=float),
    queries: wp.array(dtype=int),
):
    """The floors of the rays a launch traced again (``items``, the renderer's list of them),
    with its meshes and rays: thread i queries item i's ray from the origin once (``paths`` 0) or
    follows the two-bounce floor's pattern (:func:`_bare_path`, ``paths`` 1)."""
    i = wp.tid()
    row = items[i][0]
    r = items[i][1]
    room = scene.row_room[row]
    d = wp.vec3()
    if r < t.grid_rays:
        d = t.directions[room, r]
    else:
        ray = body_ray(
            t.body_box, t.body_grid, t.body_jitter, t.radar_rotations[room], row, r - t.grid_rays
        )
        d = ray.direction
        meets = meets_parts(
            t.origins[room], d, t.max_distance, t.part_count, t.part_lo, t.part_hi, row
        )
        if ray.found == 0 or not meets:  # rays the tracer drops before their first query
            seen[i] = 0.0
            queries[i] = 0
            return
    mesh, body, origin = scene.rooms[room], scene.bodies[row], t.origins[room]
    if paths == 1:
        total, made = _bare_path(mesh, body, origin, d, t.max_distance)
        seen[i] = total
        queries[i] = made
    else:
        h = _bare_hit(mesh, body, origin, d, t.max_distance)
        seen[i] = h[3]
        queries[i] = 1


def _floors(scene, renderer: Renderer, device: str, rows: int, kernels=("floor",)) -> dict:
    """Per name in ``kernels``, (seconds per frame, closest-hit queries per primary ray) of a bare
    query kernel over ``rows`` frames of refitted bodies, for the renderer's primary rays (those
    over the bodies' box at the cell centres of the first frame's box), the meshes built once for
    all: "floor" ``_bare_queries`` (one query per ray), "paths" ``_bare_paths`` (the two-bounce
    floor)."""
    radar, cfg = renderer.radar, renderer.config
    dev = check_device(device)
    pose = RadarPose(scene["radar_position"], scene["radar_rotation"])
    room = build_mesh(
        wp.array(scene["room_vertices"].astype(np.float32), dtype=wp.vec3, device=dev),
        wp.array(scene["room_faces"].astype(np.int32).ravel(), dtype=wp.int32, device=dev),
    )
    verts = scene["body_vertices"]
    idx = wp.array(scene["body_faces"].astype(np.int32).ravel(), dtype=wp.int32, device=dev)
    meshes = [
        build_mesh(
            wp.array(verts[k % len(verts)].astype(np.float32), dtype=wp.vec3, device=dev), idx
        )
        for k in range(rows)
    ]
    ids = wp.array(np.array([m.id for m in meshes], np.uint64), dtype=wp.uint64, device=dev)
    dirs = ray_directions(radar, cfg, 0)[0]
    if cfg.num_rays > cfg.num_grid_rays:
        boxes, grids = renderer._body_boxes(scene["body_vertices"][:1], 0)
        for box, (na, ne, _) in zip(boxes[0], grids[0], strict=True):
            az = box[0] + (np.arange(na) + 0.5) * (box[2] - box[0]) / max(na, 1)
            el = box[1] + (np.arange(ne) + 0.5) * (box[3] - box[1]) / max(ne, 1)
            az, el = (x.ravel() for x in np.meshgrid(az, el, indexing="ij"))
            body = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], -1)
            dirs = np.concatenate([dirs, body])
    d = wp.array((dirs @ pose.rotation.T).astype(np.float32), dtype=wp.vec3, device=dev)
    origin = wp.vec3(*pose.to_world(np.asarray(radar.tx_position_m)).astype(np.float32))
    args = [room.id, ids, origin, d, float(2 * radar.max_range_m)]
    out = {}
    for name in kernels:
        hits = wp.zeros((rows, len(dirs)), dtype=float, device=dev)
        kernel, outputs = _bare_queries, [hits]
        if name == "paths":
            queries = wp.zeros((rows, len(dirs)), dtype=int, device=dev)
            kernel, outputs = _bare_paths, [hits, queries]
        best = _best_launch_seconds(kernel, hits.shape, args, outputs, device)
        out[name] = (best / rows, float(queries.numpy().mean()) if name == "paths" else 1.0)
    return out


def _best_launch_seconds(kernel, dim, inputs: list, outputs: list, device: str) -> float:
    """[s] The fastest of three launches of ``kernel`` after one that warms it up."""

    def launch():
        wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=device)

    _timed(launch, device)
    return min(_timed(launch, device) for _ in range(3))


def _floor_seconds_per_frame(scene, renderer: Renderer, device: str, rows: int) -> float:
    """Seconds per frame of the floor (one closest-hit query per primary ray)."""
    return _floors(scene, renderer, device, rows)["floor"][0]


RENDER_OPTIONS: dict = {}
"""RenderConfig options of every timed renderer (``run --no-reuse-static`` sets reuse_static)."""


def _renderer(
    scene, preset: str, device: str, rays: tuple[int, int], launch: int, seed: int = 0, **options
):
    radar = radar_preset(preset)
    mesh = TriangleMesh(scene["room_vertices"], scene["room_faces"], scene["room_materials"])
    pose = RadarPose(scene["radar_position"], scene["radar_rotation"])
    cfg = _config(rays, frames_per_launch=launch, **{**RENDER_OPTIONS, **options})
    return Renderer(radar, mesh, pose, cfg, device=device, seed=seed)


def _config(rays: tuple[int, ...], **options) -> RenderConfig:
    """The render config of a ray budget (AZ, EL) or (AZ, EL, BAZ, BEL)."""
    body = tuple(rays[2:4]) or (0, 0)
    return RenderConfig(
        rays[0], rays[1], body_rays_azimuth=body[0], body_rays_elevation=body[1], **options
    )


def rms_db_change(a_w: np.ndarray, b_w: np.ndarray, within_db: float = 20.0) -> float:
    """[dB] rms of 10 log10(a / b) over the pixels within ``within_db`` of either map's peak, for
    two power maps [W] of one view."""
    a, b = (10 * np.log10(np.asarray(m, np.float64) + 1e-30) for m in (a_w, b_w))
    keep = (a > a.max() - within_db) | (b > b.max() - within_db)
    return float(np.sqrt(np.mean((a - b)[keep] ** 2)))


def convergence(
    scene, preset: str, device: str, budgets, bounces: int = 2, repeats: int = 1
) -> list[dict]:
    """The scene's first frame, noise off, at each ray budget, ``repeats`` times with fresh jitter
    seeds; per consecutive pair of budgets, the rms dB change of each view per repeat and its mean
    (the issue asks < 0.5 dB per doubling)."""
    maps = {}
    for r in range(repeats):
        for k, rays in enumerate(budgets):
            seed = 10 + k + 100 * r
            ren = _renderer(
                scene, preset, device, rays, 1, seed=seed, add_noise=False, bounces=bounces
            )
            out = ren.render(_bodies(scene, 1), seed=1)
            maps[r, k] = (out.horizontal[0], out.vertical[0])
    rows = []
    for k in range(len(budgets) - 1):
        (lo, hi) = budgets[k : k + 2]
        per = {
            view: [rms_db_change(maps[r, k][v], maps[r, k + 1][v]) for r in range(repeats)]
            for v, view in enumerate(("horizontal", "vertical"))
        }
        rows.append(
            {
                "preset": preset,
                "bounces": bounces,
                "rays_low": lo[0] * lo[1],
                "rays_high": hi[0] * hi[1],
                "body_rays_low": int(np.prod(lo[2:4])) if len(lo) > 2 else 0,
                "body_rays_high": int(np.prod(hi[2:4])) if len(hi) > 2 else 0,
                "horizontal_rms_db": float(np.mean(per["horizontal"])),
                "vertical_rms_db": float(np.mean(per["vertical"])),
                "horizontal_rms_db_each": per["horizontal"],
                "vertical_rms_db_each": per["vertical"],
            }
        )
    return rows


def _bodies(scene, frames: int | None = None, faces=None, vertices=None) -> BodySequence:
    v = scene["body_vertices"] if vertices is None else vertices
    f = scene["body_faces"] if faces is None else faces
    if frames is not None:
        v = np.concatenate([v] * (frames // len(v) + 1))[:frames]
    mats = np.full(len(f), scene["body_materials"][0], np.int32)
    return BodySequence(v.astype(np.float32), f.astype(np.int32), mats)


def _timed(fn, device) -> float:
    dev = check_device(device)
    wp.synchronize_device(dev)
    t0 = time.perf_counter()
    fn()
    wp.synchronize_device(dev)
    return time.perf_counter() - t0


def _queries_per_row(renderer: Renderer, rows: int | None = None) -> float:
    """Closest-hit queries per row of the renderer's last launch (NaN for a package from before
    the tracer counted them, as ``benchmarks/gpu/render_ab.sh`` may time), with the traces
    without bodies of the last render (``RenderConfig.reuse_static``) shared over its ``rows``."""
    if not hasattr(renderer, "last_launch_queries"):
        return float("nan")
    static = renderer.static_queries() / rows if rows and hasattr(renderer, "static_queries") else 0
    return float(renderer.last_launch_queries().mean()) + static


def _traced_per_row(renderer: Renderer) -> float:
    """Rays traced per row of the last launch (all of them before ``reuse_static``)."""
    if not hasattr(renderer, "last_launch_traced_rays"):
        return float(renderer.config.num_rays)
    return float(renderer.last_launch_traced_rays().mean())


def _sequences_per_row(renderer: Renderer) -> float:
    """Choice sequences traced per row of the last launch (NaN for a package from before they
    were counted)."""
    if not hasattr(renderer, "last_launch_traced_sequences"):
        return float("nan")
    return float(renderer.last_launch_traced_sequences().mean())


def measure(scene, preset, device, rays, frames, launch, repeats: int = 1) -> dict:
    """Frame pairs/s of ``renderer.render`` over ``frames`` frames and of ``if_samples`` (trace
    and synthesis only), each the median of ``repeats`` renders after a warm-up (one render on a
    card varies by about 5 % from run to run, so a change smaller than that needs several), with
    the floor and the tracer's counts of the last render."""
    if repeats < 1:
        raise ValueError(f"measure: repeats must be at least 1, got {repeats}")
    renderer = _renderer(scene, preset, device, rays, launch)
    warm = _bodies(scene, min(frames, launch))
    renderer.render(warm)  # compilation and allocation
    bodies = _bodies(scene, frames)
    t_ifs, t_alls = [], []
    for _ in range(repeats):  # alternating, so both see the same drift of the machine
        t_ifs.append(_timed(lambda: renderer.if_samples(bodies), device))
        t_alls.append(_timed(lambda: renderer.render(bodies), device))
    t_if, t_all = float(np.median(t_ifs)), float(np.median(t_alls))
    n = renderer.config.num_rays
    hits = _queries_per_row(renderer, frames * renderer.radar.chirps_per_frame)
    traced = _traced_per_row(renderer)
    sequences = _sequences_per_row(renderer)
    floor = _floor_seconds_per_frame(scene, renderer, device, launch)
    per_frame = t_all / frames
    return {
        "preset": preset,
        "device": device,
        "rays_per_frame": n,
        "bounces": renderer.config.bounces,
        "synthesis": renderer.config.synthesis,
        "frames": frames,
        "frames_per_launch": launch,
        "room_triangles": int(len(scene["room_faces"])),
        "body_triangles": int(len(bodies.faces)),
        "repeats": repeats,
        "frame_pairs_per_s": frames / t_all,
        # The slowest and the fastest of the renders.
        "frame_pairs_per_s_range": [frames / max(t_alls), frames / min(t_alls)],
        "if_frames_per_s": frames / t_if,
        "rays_per_s": frames * n / t_all,
        "ms_per_frame": 1e3 * per_frame,
        "ms_per_frame_trace_and_synthesis": 1e3 * t_if / frames,
        "floor_ms_per_frame": 1e3 * floor,
        "ratio_to_floor": per_frame / floor,
        "ratio_to_floor_trace_and_synthesis": t_if / frames / floor,
        # The floor makes one closest-hit query per primary ray; the tracer this many (with
        # reuse_static, the traces without bodies shared over the frames).
        "closest_hits_per_ray": hits / n,
        "reuse_static": bool(getattr(renderer.config, "reuse_static", False)),
        # Rays traced per row of the last launch, of rays_per_frame.
        "traced_rays_per_frame": traced,
        # Their choice sequences traced (2^(K-1) per ray at most).
        "traced_sequences_per_frame": sequences,
    }


@contextlib.contextmanager
def _timed_cpu_launches(totals: dict[str, float]):
    """Adds each kernel's wall time [ms] to ``totals`` while inside (CPU launches are
    synchronous; Warp's activity timing covers CUDA only)."""
    launch = wp.launch

    def timed(kernel, *args, **kwargs):
        t0 = time.perf_counter()
        launch(kernel, *args, **kwargs)
        totals[kernel.key] = totals.get(kernel.key, 0.0) + 1e3 * (time.perf_counter() - t0)

    wp.launch = timed
    try:
        yield
    finally:
        wp.launch = launch


def kernel_breakdown(scene, preset, device, rays, frames, launch) -> dict:
    """[ms per frame] of each activity of ``render``: kernels and copies from Warp's timing on
    CUDA, kernels by wall time on the CPU; and the tracer's time per closest-hit query against the
    floor kernel's (one query per ray) as a ratio."""
    renderer = _renderer(scene, preset, device, rays, launch)
    renderer.render(_bodies(scene, launch))
    bodies = _bodies(scene, frames)
    last = _keep_last_trace_inputs(renderer)
    totals: dict[str, float] = {}
    if check_device(device).is_cpu:
        with _timed_cpu_launches(totals):
            renderer.render(bodies)
    else:
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        renderer.render(bodies)
        for r in wp.timing_end():
            name = r.name.split("_", 1)[0] if r.name.startswith("memcpy") else r.name
            totals[name] = totals.get(name, 0.0) + r.elapsed
    top = {k: v / frames for k, v in sorted(totals.items(), key=lambda kv: -kv[1])}
    n = renderer.config.num_rays
    hits = _queries_per_row(renderer, frames * renderer.radar.chirps_per_frame)
    floors = _floors(scene, renderer, device, launch, ("floor", "paths"))
    floor_ms = 1e3 * floors["floor"][0]
    paths_s, paths_per_ray = floors["paths"]
    # The tracer's kernels, together: trace_paths (two passes before), then
    # trace_first and trace_sequences (RenderConfig.trace_steps "wavefront"); Warp's CUDA timing
    # names them "forward kernel NAME_HASH" (a pattern on the old names matched none and gave NaN).
    passes = [v for k, v in top.items() if k.split()[-1].startswith("trace_")]
    trace_ms = sum(passes) if passes else float("nan")
    per_query = trace_ms / (hits * renderer.radar.chirps_per_frame)
    changed = _changed_floors(renderer, last, device)
    return {
        "preset": preset,
        "rays_per_frame": n,
        "ms_per_frame": top,
        "trace_ms_per_frame": trace_ms,
        "closest_hits_per_ray": hits / n,
        "floor_ms_per_frame": floor_ms,
        # The tracer's time per query over the floor's (both query the room, then the bodies; a
        # frame has one row per chirp, the floor's time is per row).
        "trace_ratio_to_floor_per_query": per_query / (floor_ms / n),
        # The two-bounce floor: the tracer's queries (first hit, mirror ray, crossing, next hits,
        # visibility rays) with nothing else, so its time per query prices the incoherent
        # secondary rays alone.
        "two_bounce_floor_ms_per_frame": 1e3 * paths_s,
        "two_bounce_floor_queries_per_ray": paths_per_ray,
        "trace_ratio_to_two_bounce_floor_per_query": per_query
        / (1e3 * paths_s / (paths_per_ray * n)),
        # The same two floors over only the rays the last launch traced again, with its meshes
        # and rays (reuse_static; NaN without): what the queries of the rays the bodies change
        # cost with nothing else, against trace_ms_per_frame (which holds the room's traces too).
        **changed,
    }


def _keep_last_trace_inputs(renderer: Renderer) -> dict:
    """A dict that holds, after each render, the tracer's inputs (scene, materials, tracing) and
    rows of the last launch's trace of the rays its bodies change (``Renderer._trace_changed``)."""
    last: dict = {}
    trace = getattr(renderer, "_trace_changed", None)
    if trace is None:
        return last

    def keep(inputs, count, *rest):
        last.update(inputs=list(inputs), rows=count)
        return trace(inputs, count, *rest)

    renderer._trace_changed = keep
    return last


def _changed_floors(renderer: Renderer, last: dict, device: str) -> dict:
    """[ms per frame] of ``_bare_listed``'s two floors over the items the last launch traced again
    (best of three launches, over that launch's rows), and their queries per item; NaN where
    nothing was traced again or the tracer takes no ``Tracing`` (an older package)."""
    nan = float("nan")
    out = {
        "changed_rays_floor_ms_per_frame": nan,
        "changed_two_bounce_floor_ms_per_frame": nan,
        "changed_two_bounce_floor_queries_per_item": nan,
    }
    total = int(getattr(renderer, "_traced_rays", 0) or 0)
    if not last or not total or Tracing is None:
        return out
    dev = check_device(device)
    scene, _, tracing = last["inputs"][:3]
    items = renderer._listed[:total]
    seen = wp.zeros(total, dtype=float, device=dev)
    queries = wp.zeros(total, dtype=int, device=dev)
    for paths, key in ((0, "changed_rays_floor"), (1, "changed_two_bounce_floor")):
        args = [scene, tracing, items, paths]
        best = _best_launch_seconds(_bare_listed, total, args, [seen, queries], device)
        out[f"{key}_ms_per_frame"] = 1e3 * best / last["rows"]
    out["changed_two_bounce_floor_queries_per_item"] = float(queries.numpy().mean())
    return out


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _bvh(constructor: str) -> tuple[dict, contextlib.AbstractContextManager]:
    """The RenderConfig options that build every mesh's BVH with ``constructor`` ("warp": Warp's
    choice per device), and the context to render in (an older package: its module's switch)."""
    if "bvh_constructor" in {f.name for f in dataclasses.fields(RenderConfig)}:
        return {"bvh_constructor": constructor}, contextlib.nullcontext()
    return {}, geometry.bvh_constructor(None if constructor == "warp" else constructor)


def agreement(scene, preset, rays, bvh: str = "sah", fused_math: bool = False) -> list[dict]:
    """Heatmaps rendered on CPU and CUDA from the same scene, seeds and rays; every mesh's BVH
    built by ``bvh`` (by default the renderer's, SAH, the same tree on both; None: Warp's default
    per device, SAH on the CPU and LBVH on CUDA), the tracer compiled with or without fused
    multiply-adds (by default without, as the renderer)."""
    out = []
    bodies = _bodies(scene, 4)
    options, built = _bvh(bvh)
    with built:
        for synthesis in ("exact", "binned"):
            maps = {}
            for device in ("cpu", "cuda"):
                r = _renderer(
                    scene,
                    preset,
                    device,
                    rays,
                    4,
                    add_noise=False,
                    synthesis=synthesis,
                    fused_math=fused_math,
                    **options,
                )
                maps[device] = r.render(bodies, seed=1)
            for view in ("horizontal", "vertical"):
                rel = _relative(getattr(maps["cuda"], view), getattr(maps["cpu"], view))
                out.append(
                    {
                        "preset": preset,
                        "rays": "x".join(map(str, rays)),
                        "bvh": "warp default" if bvh == "warp" else bvh,
                        "fused_math": fused_math,
                        "view": view,
                        "synthesis": synthesis,
                        "relative_l2": rel,
                    }
                )
    return out


def bvh_sensitivity(scene, preset, rays, a: str = "sah", b: str = "median") -> list[dict]:
    """CPU heatmaps with every mesh's BVH built by ``a`` and by ``b``: what the tree alone changes
    (the order in which it offers faces at one distance; nothing while no faces coincide)."""
    out, maps = [], {}
    bodies = _bodies(scene, 4)
    for ctor in (a, b):
        options, built = _bvh(ctor)
        with built:  # the body meshes are built at render time
            r = _renderer(
                scene, preset, "cpu", rays, 4, add_noise=False, synthesis="exact", **options
            )
            maps[ctor] = r.render(bodies, seed=1)
    for view in ("horizontal", "vertical"):
        rel = _relative(getattr(maps[b], view), getattr(maps[a], view))
        out.append(
            {
                "preset": preset,
                "rays": "x".join(map(str, rays)),
                "bvh": f"{a} vs {b}",
                "view": view,
                "relative_l2": rel,
            }
        )
    return out


def determinism(scene, preset, rays) -> list[dict]:
    """Two CUDA renders of the same frames and seed (binned synthesis, whose float atomics vary in
    sum order), first in the default mode and then with ``RenderConfig(deterministic=True)``."""
    out = []
    bodies = _bodies(scene, 8)
    for deterministic in (False, True):
        r = _renderer(scene, preset, "cuda", rays, 4, deterministic=deterministic)
        a, b = r.render(bodies, seed=3), r.render(bodies, seed=3)
        for view in ("horizontal", "vertical"):
            x, y = getattr(a, view), getattr(b, view)
            out.append(
                {
                    "preset": preset,
                    "deterministic": deterministic,
                    "view": view,
                    "identical": bool(np.array_equal(x, y)),
                    "relative_l2": _relative(x, y),
                }
            )
    return out


def _room_copies(scene, count: int, frames: int):
    """``count`` copies of the scene's room and radar, copy k turned by k x 40 deg about z and
    shifted 20 k m along x, and the person carried along for ``frames`` frames: (meshes, poses,
    bodies)."""
    meshes, poses, bodies = [], [], []
    for k in range(count):
        yaw = np.radians(40.0 * k)
        turn = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        shift = np.array([20.0 * k, 0.0, 0.0])
        meshes.append(
            TriangleMesh(
                scene["room_vertices"] @ turn.T + shift,
                scene["room_faces"],
                scene["room_materials"],
            )
        )
        poses.append(
            RadarPose(scene["radar_position"] @ turn.T + shift, turn @ scene["radar_rotation"])
        )
        bodies.append(_bodies(scene, frames, vertices=scene["body_vertices"] @ turn.T + shift))
    return meshes, poses, bodies


def measure_rooms(scene, preset, device, rays, frames, launch, rooms) -> dict:
    """Frame pairs/s of ``rooms`` sequences of ``frames`` frames, one per room, rendered through
    shared launches and one after another (each alone), on one renderer holding every room: the
    faster of two timings each, taken in turn after both ways ran once (compilation, the arrays
    for every room's trace without bodies, the trees of every launch row's bodies)."""
    meshes, poses, bodies = _room_copies(scene, rooms, frames)
    cfg = _config(rays, frames_per_launch=launch)
    renderer = Renderer(radar_preset(preset), meshes, poses, cfg, device=device, seed=0)
    jobs = [RenderJob(b, room=k) for k, b in enumerate(bodies)]

    def shared():
        renderer.render_jobs(jobs)

    def alone():
        for job in jobs:
            renderer.render_jobs([job])

    shared(), alone()
    t_shared, t_alone = np.min(
        [[_timed(shared, device), _timed(alone, device)] for _ in range(2)], 0
    )
    return {
        "preset": preset,
        "device": device,
        "rays_per_frame": cfg.num_rays,
        "rooms": rooms,
        "frames_per_room": frames,
        "frames_per_launch": launch,
        "frame_pairs_per_s_shared_launches": rooms * frames / t_shared,
        "frame_pairs_per_s_one_room_at_a_time": rooms * frames / t_alone,
    }


def _subdivided(scene, times: int):
    import trimesh

    v, f = scene["body_vertices"], scene["body_faces"]
    frames = []
    for k in range(len(v)):
        vk, fk = v[k], f
        for _ in range(times):
            vk, fk = trimesh.remesh.subdivide(vk, fk)
        frames.append(vk)
    return np.stack(frames), fk


def _budgets(rays: list[str]) -> list[tuple[int, int, int, int]]:
    """Ray budgets "AZxEL" or "AZxEL+BAZxBEL" -> (rays across azimuth, across elevation, over the
    bodies' box across azimuth, across elevation; 0, 0 without)."""
    out = []
    for b in rays:
        grid, _, body = b.partition("+")
        out.append(
            tuple(int(x) for x in grid.split("x"))
            + tuple(int(x) for x in (body or "0x0").split("x"))
        )
    return out


def run(args) -> dict:
    if args.no_reuse_static:
        RENDER_OPTIONS["reuse_static"] = False
    scene = dict(np.load(args.scene)) if args.scene else _simulate(args.frames)
    dev = check_device(args.device)
    result = {
        "machine": platform.node(),
        "device": args.device,
        "card": dev.name,
        "warp": wp.config.version,
        "presets": [],
        "rays_curve": [],
        "triangles_curve": [],
        "agreement": [],
        "kernels": [],
        "determinism": [],
    }
    budgets = _budgets(args.rays)
    for preset in args.presets:
        for rays in budgets:
            m = measure(scene, preset, args.device, rays, args.frames, args.launch, args.repeats)
            print(json.dumps(m))
            result["presets"].append(m)
    if args.rooms > 1:
        result["rooms"] = []
        for preset in args.presets:
            for rays in budgets:
                m = measure_rooms(
                    scene, preset, args.device, rays, args.room_frames, args.launch, args.rooms
                )
                print(json.dumps(m))
                result["rooms"].append(m)
    if args.curves:
        for rays in ((128, 96), (256, 192), (512, 384), (1024, 768), (1448, 1086)):
            if rays[0] * rays[1] > args.max_rays:
                continue
            m = measure(scene, "rfpose", args.device, rays, args.frames, args.launch)
            print(json.dumps(m))
            result["rays_curve"].append(m)
        for times in (0, 1, 2):
            v, f = _subdivided(scene, times)
            sub = dict(scene, body_vertices=v, body_faces=f)
            m = measure(sub, "rfpose", args.device, (512, 384), args.frames, args.launch)
            print(json.dumps(m))
            result["triangles_curve"].append(m)
    if not args.no_checks:
        for preset in args.presets:
            k = kernel_breakdown(scene, preset, args.device, budgets[-1], args.frames, args.launch)
            print(json.dumps(k))
            result["kernels"].append(k)
    if args.device != "cpu" and not args.no_checks:
        body_rays = (256, 192, 128, 128)
        result["agreement"] = (
            agreement(scene, "lowres", (96, 64))
            + agreement(scene, "rfpose", (256, 192))
            + agreement(scene, "rfpose", body_rays)
            + agreement(scene, "rfpose", body_rays, bvh="warp")
            + agreement(scene, "rfpose", body_rays, fused_math=True)
        )
        print(json.dumps(result["agreement"]))
        result["bvh_sensitivity"] = bvh_sensitivity(scene, "rfpose", body_rays)
        print(json.dumps(result["bvh_sensitivity"]))
        # Last: deterministic mode stays on for the tracer module once set.
        result["determinism"] = determinism(scene, "rfpose", (256, 192))
        print(json.dumps(result["determinism"]))
    if args.out:
        atomic_write_json(args.out, result)
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("save")
    s.add_argument("--out", required=True)
    s.add_argument("--frames", type=int, default=64)
    r = sub.add_parser("run")
    r.add_argument("--scene", default=None, help="saved scene (.npz); default: simulate one")
    r.add_argument("--device", default="cpu")
    r.add_argument("--presets", nargs="+", default=["lowres"])
    r.add_argument("--rays", nargs="+", default=["96x64"], help="budgets AZxEL")
    r.add_argument("--frames", type=int, default=64)
    r.add_argument("--launch", type=int, default=16, help="frames per launch")
    r.add_argument(
        "--repeats", type=int, default=1, help="renders per budget, their median reported"
    )
    r.add_argument("--curves", action="store_true", help="time vs rays and vs triangles")
    r.add_argument("--max-rays", type=int, default=1_600_000)
    r.add_argument(
        "--rooms", type=int, default=1, help="also time this many rooms through shared launches"
    )
    r.add_argument(
        "--room-frames", type=int, default=8, help="frames per room's sequence with --rooms"
    )
    r.add_argument("--out", default=None, help="JSON file to write")
    r.add_argument(
        "--no-reuse-static",
        action="store_true",
        help="trace every ray of every frame (RenderConfig(reuse_static=False))",
    )
    r.add_argument(
        "--no-checks",
        action="store_true",
        help="timings only: no kernel breakdown, CPU agreement or determinism runs",
    )
    c = sub.add_parser("converge", help="heatmap change [dB rms] as the rays per frame grow")
    c.add_argument("--scene", default=None, help="saved scene (.npz); default: simulate one")
    c.add_argument("--device", default="cpu")
    c.add_argument("--preset", default="rfpose")
    c.add_argument("--rays", nargs="+", default=["1024x768", "1448x1086"], help="budgets AZxEL")
    c.add_argument("--bounces", type=int, default=2)
    c.add_argument("--repeats", type=int, default=1, help="fresh jitter seeds per budget")
    c.add_argument("--out", default=None, help="JSON file to write")
    a = p.parse_args()
    if getattr(a, "repeats", 1) < 1:
        p.error(f"--repeats must be at least 1, got {a.repeats}")
    if a.cmd == "save":
        save(a.out, a.frames)
    elif a.cmd == "converge":
        scene = dict(np.load(a.scene)) if a.scene else _simulate(2)
        budgets = _budgets(a.rays)
        rows = convergence(scene, a.preset, a.device, budgets, a.bounces, a.repeats)
        for row in rows:
            print(json.dumps(row))
        if a.out:
            atomic_write_json(a.out, {"card": check_device(a.device).name, "rows": rows})
    else:
        run(a)


if __name__ == "__main__":
    main()
