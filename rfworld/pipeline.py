"""The corpus job: plan sequences, simulate each, render it, label it and write it.

This is the one place that imports sim, rf_render and datasets together; each stage stays unaware of
the others. ``generate_corpus`` is what the ``generate_dataset`` command runs.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import hashlib
import itertools
import math
import multiprocessing
import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

import rfworld
from rfworld.datasets.schema import KEYPOINT_NAMES, SKELETON_EDGES, STORAGES, read_manifest
from rfworld.datasets.sequence import SequenceData
from rfworld.datasets.splits import make_splits, subject_groups
from rfworld.datasets.writer import CorpusWriter, check_output_dir, write_entry
from rfworld.errors import InputError
from rfworld.rf_render import (
    BodySequence,
    MaterialTable,
    RadarPose,
    RenderConfig,
    Renderer,
    TriangleMesh,
    ViewGrid,
    load_radar,
    radar_preset,
)
from rfworld.rf_render.device import check_device
from rfworld.sim import (
    ACTION_CLASSES,
    Episode,
    Room,
    draw_identity,
)
from rfworld.sim import keypoint_names as sim_keypoint_names
from rfworld.sim.room_generator import ROOM_KINDS, generate_room
from rfworld.sim.timeline import TIMELINE_VERSION, simulate_episode

ROOM_KIND_ORDER = tuple(ROOM_KINDS)
"""Room types assigned to rooms 0, 1, 2, ... in turn."""

BOX_MARGIN_M = 0.15
"""Margin [m] added around the projected keypoints to make a ground-truth box."""


@dataclass(frozen=True)
class CorpusConfig:
    """What to generate.

    Attributes:
      rooms: number of rooms (>= 1).
      subjects: number of identities (>= 1).
      sequences_per_subject: sequences per identity as primary subject, each in another room
        (at least 2 where there are 2 rooms or more, so re-identification crosses rooms).
      duration_s: length of each sequence [s].
      through_wall: share of the rooms (seeded per room) whose radar sits in the adjacent room,
        0.3-1.0 m behind the radar wall, seeing through it [0..1].
      minutes_per_subject: when > 0, sets the sequences per identity to
        ceil(60 minutes_per_subject / duration_s) (at least 2 with 2 rooms or more) [min].
      radar: a radar preset's name or a radar file's path (``rfworld.rf_render.radar``).
      rays_azimuth: primary rays across azimuth (0: the preset's default).
      rays_elevation: primary rays across elevation (0: the preset's default).
      body_rays_azimuth, body_rays_elevation: more primary rays over the people's angular box in
        each frame, across azimuth and elevation (0, 0: none), for people's returns converged at
        a fraction of the cost of as many more rays over the field of view.
      seed: corpus seed; every sequence's seed derives from it and the sequence id.
      max_people: most people in one sequence (1 to 3).
      storage: how heatmaps are stored (``rfworld.datasets.schema.STORAGES``): ``float32`` power,
        or ``float16`` log power (half the size; readers return float32 power either way).
      complex_field: also store each view's beamformed complex field (``radar/field_*``).
    """

    rooms: int = 2
    subjects: int = 2
    sequences_per_subject: int = 2
    duration_s: float = 60.0
    radar: str = "lowres"
    rays_azimuth: int = 0
    rays_elevation: int = 0
    body_rays_azimuth: int = 0
    body_rays_elevation: int = 0
    seed: int = 0
    max_people: int = 3
    minutes_per_subject: float = 0.0
    through_wall: float = 0.0
    storage: str = "float32"
    complex_field: bool = False

    @property
    def requested_sessions_per_subject(self) -> int:
        """Sequences per identity as primary subject that the fields ask for
        (``sequences_per_subject``, or what ``minutes_per_subject`` implies)."""
        if self.minutes_per_subject > 0:
            return math.ceil(60 * self.minutes_per_subject / self.duration_s - 1e-9)
        return self.sequences_per_subject

    @property
    def sessions_per_subject(self) -> int:
        """Sequences per identity as primary subject: the request, at least 2 with 2 rooms or
        more (so re-identification crosses rooms)."""
        return max(self.requested_sessions_per_subject, 2 if self.rooms >= 2 else 1)

    def validated(self) -> CorpusConfig:
        """Returns self after checking every field.

        Raises:
          InputError: naming the field and what is allowed.
        """
        for name in ("rooms", "subjects", "sequences_per_subject"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise InputError(f"{name}: must be an integer >= 1 (got {v})", (name,))
        if not isinstance(self.max_people, int) or not 1 <= self.max_people <= 3:
            raise InputError(
                f"max_people: must be 1, 2 or 3 (got {self.max_people})", ("max_people",)
            )
        if not 0 <= self.through_wall <= 1:
            raise InputError(
                f"through_wall: must be in [0, 1] (got {self.through_wall})", ("through_wall",)
            )
        if not 0 <= self.minutes_per_subject <= 6000:
            raise InputError(
                f"minutes_per_subject: must be in [0, 6000] min (got {self.minutes_per_subject})",
                ("minutes_per_subject",),
            )
        if not 0.5 <= self.duration_s <= 3600:
            raise InputError(
                f"duration_s: must be in [0.5, 3600] s (got {self.duration_s})", ("duration_s",)
            )
        for name in ("rays_azimuth", "rays_elevation"):
            v = getattr(self, name)
            if v != 0 and not 8 <= v <= 8192:
                raise InputError(f"{name}: must be 0 or in [8, 8192] (got {v})", (name,))
        body = (self.body_rays_azimuth, self.body_rays_elevation)
        if body != (0, 0) and not all(8 <= v <= 4096 for v in body):
            raise InputError(
                f"body_rays_azimuth, body_rays_elevation: must both be 0 or both in [8, 4096] "
                f"(got {body[0]} and {body[1]})",
                ("body_rays_azimuth", "body_rays_elevation"),
            )
        if self.storage not in STORAGES:
            raise InputError(
                f"storage {self.storage}: choose one of: {', '.join(STORAGES)}", ("storage",)
            )
        try:
            radar_preset(self.radar)
        except InputError as exc:
            raise InputError(f"radar: {exc}", ("radar",)) from None
        return self

    def render_config(self) -> RenderConfig:
        default = load_radar(self.radar).rays
        return RenderConfig(
            rays_azimuth=self.rays_azimuth or default[0],
            rays_elevation=self.rays_elevation or default[1],
            body_rays_azimuth=self.body_rays_azimuth,
            body_rays_elevation=self.body_rays_elevation,
            complex_field=self.complex_field,
        )


@dataclass(frozen=True)
class PlannedSequence:
    """One sequence of the plan: its id, its people (identity ids, the first the primary subject),
    room index and seed."""

    sequence_id: str
    subjects: tuple[int, ...]
    room: int
    seed: int


def derive_seed(corpus_seed: int, name: str) -> int:
    """A 31-bit seed from the corpus seed and a name (stable across Python versions)."""
    digest = hashlib.sha256(f"{corpus_seed}:{name}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def plan_sequences(cfg: CorpusConfig) -> list[PlannedSequence]:
    """Subject s's k-th sequence plays in room (s + k) mod rooms, so each subject visits
    min(sessions, rooms) rooms; 1 to ``max_people`` people (the count drawn from the sequence's
    seed), the partners drawn from the primary subject's split group (train / val / test), so the
    cross-subject and re-ID splits stay identity-disjoint."""
    groups = subject_groups(cfg.subjects, cfg.seed)
    members = {g: sorted(i for i, h in groups.items() if h == g) for g in set(groups.values())}
    plan = []
    for s in range(cfg.subjects):
        others = [i for i in members[groups[s]] if i != s]
        for k in range(cfg.sessions_per_subject):
            room = (s + k) % cfg.rooms
            sid = f"s{s:03d}_r{room:02d}_{k:02d}"
            seed = derive_seed(cfg.seed, sid)
            count = min(len(others) + 1, 1 + seed % cfg.max_people)
            rng = np.random.default_rng([seed, 7])
            partners = [others[i] for i in rng.permutation(len(others))[: count - 1]]
            plan.append(PlannedSequence(sid, (s, *partners), room, seed))
    return plan


def make_room(cfg: CorpusConfig, index: int) -> Room:
    """Room ``index`` of the corpus: the room types in turn, each layout seeded by its name; a
    ``through_wall`` share of them (seeded) with the radar behind the wall."""
    kind = ROOM_KIND_ORDER[index % len(ROOM_KIND_ORDER)]
    name = f"room{index:02d}"
    behind = derive_seed(cfg.seed, f"{name}:through_wall") % 10_000 < cfg.through_wall * 10_000
    return generate_room(name, kind, derive_seed(cfg.seed, name), through_wall=behind)


def _material_ids(table: MaterialTable, names: tuple[str, ...], index: np.ndarray) -> np.ndarray:
    return np.array([table.index(n) for n in names], dtype=np.int32)[index]


def boxes_from_keypoints(
    keypoints_radar: np.ndarray, grid: ViewGrid, margin_m: float = BOX_MARGIN_M
) -> np.ndarray:
    """[T, P, 4] boxes (x0, y0, x1, y1) [pixel] around keypoints [T, P, 14, 3] [m] projected on ``grid``."""
    uv = grid.project(keypoints_radar)  # [T, P, 14, 2] (col, row)
    mx = margin_m / grid.cross.step_m
    my = margin_m / grid.depth.step_m
    rows, cols = grid.shape
    box = np.stack(
        [
            uv[..., 0].min(-1) - mx,
            uv[..., 1].min(-1) - my,
            uv[..., 0].max(-1) + mx,
            uv[..., 1].max(-1) + my,
        ],
        axis=-1,
    )
    box[..., [0, 2]] = np.clip(box[..., [0, 2]], 0, cols)
    box[..., [1, 3]] = np.clip(box[..., [1, 3]], 0, rows)
    return box.astype(np.float32)


def render_episode(
    renderer: Renderer, episode: Episode, seed: int, sequence_id: str = ""
) -> SequenceData:
    """Renders and labels one episode (the boundary from sim + rf_render into datasets)."""
    table = renderer.materials
    people = episode.people
    offsets = np.cumsum([0] + [p.vertices.shape[1] for p in people])
    faces = np.concatenate([p.faces + o for p, o in zip(people, offsets[:-1], strict=True)])
    mats = np.concatenate(
        [_material_ids(table, p.material_names, p.material_index) for p in people]
    )
    verts = np.concatenate([p.vertices for p in people], axis=1)
    for p, o0, o1 in zip(people, offsets[:-1], offsets[1:], strict=True):
        verts[~p.present, o0:o1] = (0.0, 0.0, -1000.0)  # absent people leave the scene
    refl = np.concatenate([np.full(len(p.faces), p.reflectivity, np.float32) for p in people])
    maps = renderer.render(BodySequence(verts, faces.astype(np.int32), mats, refl), seed=seed)
    pose = renderer.pose
    keypoints = np.stack([pose.to_radar(p.keypoints) for p in people], axis=1).astype(np.float32)
    grids = renderer.radar.grids
    actions = np.array(
        [[a.person, a.class_id, a.start_frame, a.end_frame] for a in episode.actions], np.int64
    ).reshape(-1, 4)
    return SequenceData(
        sequence_id=sequence_id,
        horizontal=maps.horizontal,
        vertical=maps.vertical,
        fov_horizontal=maps.fov_horizontal,
        fov_vertical=maps.fov_vertical,
        keypoints=keypoints,
        present=np.stack([p.present for p in people], axis=1),
        person_ids=np.array([p.identity.identity_id for p in people], np.int64),
        boxes_horizontal=boxes_from_keypoints(keypoints, grids.horizontal),
        boxes_vertical=boxes_from_keypoints(keypoints, grids.vertical),
        actions=actions,
        fps=episode.fps,
        room=episode.room.name,
        seed=seed,
        vitals=_vital_labels(people),
        field_horizontal=maps.field_horizontal,
        field_vertical=maps.field_vertical,
    )


def _vital_labels(people) -> dict[str, np.ndarray]:
    """The people's vital signs as [T, P] label arrays (none if any person lacks them)."""
    if not people or any(p.vitals is None for p in people):
        return {}
    fields = {
        "breathing_rate_bpm": "breathing_rate_bpm",
        "heart_rate_bpm": "heart_rate_bpm",
        "chest_displacement_m": "chest_m",
        "breathing_event": "event",
    }
    return {k: np.stack([getattr(p.vitals, a) for p in people], axis=1) for k, a in fields.items()}


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--verify", "-q", "HEAD"],
            cwd=Path(rfworld.__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else None


def _room_record(room: Room) -> dict:
    return {
        "name": room.name,
        "kind": room.kind,
        "size_m": list(room.size),
        "wall_material": room.wall_material,
        "through_wall": room.through_wall,
        "openings": [
            {
                "kind": o.kind,
                "wall": o.wall,
                "start_m": o.start_m,
                "stop_m": o.stop_m,
                "z0_m": o.z0_m,
                "z1_m": o.z1_m,
            }
            for o in room.openings
        ],
        "furniture": [
            {
                "kind": f.kind,
                "center_xy_m": list(f.center_xy),
                "size_m": list(f.size),
                "yaw_rad": f.yaw,
            }
            for f in room.furniture
        ],
        "radar_position_m": room.radar.position.tolist(),
        "radar_rotation_world_from_radar": room.radar.rotation.tolist(),
    }


def _simulate(job: tuple) -> Episode:
    """One planned sequence's motion (runs in a worker process when there are workers)."""
    room, identities, duration_s, fps, seed = job
    return simulate_episode(room, identities, duration_s, fps, seed=seed)


def _episodes(jobs: list[tuple], workers: int):
    """Yields the simulated episodes of ``jobs`` in order: in this process, or from ``workers``
    processes kept at most two jobs each ahead of the renderer (bounded memory)."""
    if workers <= 1:
        for job in jobs:
            yield _simulate(job)
        return
    ctx = multiprocessing.get_context("spawn")  # no inherited Warp or CUDA state
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        pending = collections.deque()
        queue = iter(jobs)
        for job in itertools.islice(queue, 2 * workers):
            pending.append(pool.submit(_simulate, job))
        while pending:
            episode = pending.popleft().result()
            for job in itertools.islice(queue, 1):
                pending.append(pool.submit(_simulate, job))
            yield episode


def default_workers() -> int:
    """Simulation processes by default: all cores but the one that renders and writes."""
    return max(1, (os.cpu_count() or 1) - 1)


def room_geometry(room: Room, materials: MaterialTable) -> tuple[TriangleMesh, RadarPose]:
    """A simulated room as the renderer takes it: its mesh with ``materials``' ids, and its radar."""
    mesh = TriangleMesh(
        room.mesh.vertices,
        room.mesh.faces,
        _material_ids(materials, room.mesh.material_names, room.mesh.material_index),
    )
    return mesh, RadarPose(room.radar.position, room.radar.rotation)


def room_renderer(cfg: CorpusConfig, room: Room, device: str) -> Renderer:
    """The renderer of one corpus room (its ray jitter seeded by the room's name)."""
    materials = MaterialTable()
    mesh, pose = room_geometry(room, materials)
    return Renderer(
        radar_preset(cfg.radar),
        mesh,
        pose,
        cfg.render_config(),
        materials,
        device=device,
        seed=derive_seed(cfg.seed, room.name),
    )


def generate_sequence(cfg: CorpusConfig, item: PlannedSequence, device: str) -> SequenceData:
    """One planned sequence from scratch (room, people, motion, rendering): what a Ray task runs.
    Gives the same data as the local executor, which shares rooms and renderers between items."""
    room = make_room(cfg, item.room)
    people = [draw_identity(i, cfg.seed) for i in item.subjects]
    fps = radar_preset(cfg.radar).frame_rate_hz
    episode = simulate_episode(room, people, cfg.duration_s, fps, seed=item.seed)
    return render_episode(room_renderer(cfg, room, device), episode, item.seed, item.sequence_id)


EXECUTORS = ("local", "ray")
"""Where sequences are made: ``local`` (simulation workers feeding this process's renderer) or
``ray`` (one Ray task per sequence, with a GPU share when rendering on CUDA)."""


def render_devices(device: str, render_workers: int | None) -> list[str]:
    """The device of each render process: for a bare ``cuda``, one per GPU of the host (or
    ``render_workers`` of them, spread over the GPUs in turn); else ``render_workers`` (default 1)
    on ``device``.

    Raises:
      InputError: ``render_workers`` below 1.
    """
    if render_workers is not None and render_workers < 1:
        raise InputError(
            f"render_workers: must be >= 1 (got {render_workers})", ("render_workers",)
        )
    if device == "cuda":
        import warp as wp

        gpus = max(1, wp.get_cuda_device_count())
        return [f"cuda:{k % gpus}" for k in range(render_workers or gpus)]
    return [device] * (render_workers or 1)


_RENDERERS: dict = {}
"""Renderers a rendering process keeps, by (corpus config, room index, device), the most recently
used last (each holds its launch buffers, hundreds of MB at large ray budgets)."""


def _render_job(
    cfg: CorpusConfig,
    item: PlannedSequence,
    room: Room,
    episode,
    device: str,
    out: Path,
    keep: int = 2,
) -> dict:
    """Renders and writes one sequence (in this process or a render process), keeping the
    ``keep`` renderers used last; returns its manifest entry."""
    key = (cfg, item.room, device)
    renderer = _RENDERERS.pop(key, None) or room_renderer(cfg, room, device)
    _RENDERERS[key] = renderer  # most recent last
    while len(_RENDERERS) > keep:
        _RENDERERS.pop(next(iter(_RENDERERS)))
    seq = render_episode(renderer, episode, item.seed, item.sequence_id)
    return write_entry(out, seq, list(item.subjects), item.room, cfg.storage)


def _local_sequences(cfg, todo, rooms, identities, devices, workers, out: Path):
    """Writes the sequences of ``todo`` and yields their manifest entries in plan order:
    simulation in ``workers`` processes (or here), rendering and writing here on ``devices[0]``
    or, with several devices, in one spawned process per entry (each sequence on ``devices[k %
    len(devices)]``, at most two per process in flight)."""
    fps = radar_preset(cfg.radar).frame_rate_hz
    jobs = [
        (rooms[p.room], [identities[i] for i in p.subjects], cfg.duration_s, fps, p.seed)
        for p in todo
    ]
    episodes = zip(todo, _episodes(jobs, min(workers, len(todo))), strict=True)
    if len(devices) == 1:
        for item, episode in episodes:
            yield _render_job(cfg, item, rooms[item.room], episode, devices[0], out, len(rooms))
        return
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(len(devices), mp_context=ctx) as pool:
        pending = collections.deque()
        for k, (item, episode) in enumerate(episodes):
            device = devices[k % len(devices)]
            room = rooms[item.room]
            pending.append(pool.submit(_render_job, cfg, item, room, episode, device, out))
            while len(pending) > 2 * len(devices):
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def _ray_sequences(cfg, todo, device, address):
    """Yields (item, SequenceData) as Ray tasks finish (at most two per CPU in flight)."""
    try:
        import ray
    except ImportError:
        raise InputError(
            "executor ray: Ray is not installed (pip install 'rfworld[ray]')", ("executor",)
        ) from None
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise InputError(
                f"address {address}: cannot reach a Ray cluster ({exc})", ("address",)
            ) from None
    gpus = 0.5 if device.startswith("cuda") else 0
    task = ray.remote(num_cpus=1, num_gpus=gpus)(generate_sequence)
    limit = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
    queue = iter(todo)
    running = {}
    for item in itertools.islice(queue, limit):
        running[task.remote(cfg, item, "cuda" if gpus else device)] = item
    while running:
        (done,), _ = ray.wait(list(running), num_returns=1)
        item = running.pop(done)
        for nxt in itertools.islice(queue, 1):
            running[task.remote(cfg, nxt, "cuda" if gpus else device)] = nxt
        yield item, ray.get(done)


def generate_corpus(
    out_dir: str | Path,
    cfg: CorpusConfig,
    device: str = "cpu",
    progress: bool = True,
    workers: int = 1,
    resume: bool = False,
    executor: str = "local",
    address: str | None = None,
    render_workers: int | None = None,
) -> Path:
    """Generates (or resumes) a corpus in ``out_dir``; returns the directory.

    Args:
      out_dir: corpus directory (new, empty, or a corpus of the same config to resume).
      cfg: what to generate.
      device: Warp device that renders.
      progress: show a progress bar.
      workers: simulation processes feeding the renderer (1: simulate in this process); the
        corpus is the same byte for byte whatever the count.
      resume: require an unfinished or finished corpus of this config in ``out_dir`` (without it,
        such a corpus is resumed too; a new directory is started).
      executor: one of ``EXECUTORS``; both give the same bytes.
      address: the Ray cluster for ``executor="ray"`` (None: start a local one).
      render_workers: render processes of the local executor (:func:`render_devices`; None: one
        per GPU for ``device="cuda"``, else rendering in this process); same bytes on the CPU.

    Raises:
      InputError: bad config or output directory; nothing is written then.
    """
    if executor not in EXECUTORS:
        raise InputError(
            f"executor {executor}: choose one of: {', '.join(EXECUTORS)}", ("executor",)
        )
    if not isinstance(workers, int) or workers < 1:
        raise InputError(f"workers: must be an integer >= 1 (got {workers})", ("workers",))
    cfg = cfg.validated()
    config_record = dataclasses.asdict(cfg)
    # Fields added since a corpus was made count at their defaults, so it still resumes.
    existing = check_output_dir(out_dir, config_record, dataclasses.asdict(CorpusConfig()))
    if resume and not existing:
        raise InputError(f"resume: {out_dir} holds no rfworld corpus to resume", ("resume",))
    radar = radar_preset(cfg.radar)
    made = read_manifest(out_dir) if existing else {}
    made_with, now = made.get("radar", {}), radar.to_dict()
    if any(now.get(k) != v for k, v in made_with.items() if k != "derived"):
        raise InputError(
            f"radar {cfg.radar}: differs from the radar {out_dir} was made with (a radar file "
            "edited since?); resume with the radar it was made with, or write a new corpus "
            "elsewhere",
            ("radar",),
        )
    begun_with = made.get("timeline_version", 1) if existing else None
    if begun_with not in (None, TIMELINE_VERSION):
        raise InputError(
            f"{out_dir}: begun with timeline version {begun_with}, and this rfworld makes "
            f"version {TIMELINE_VERSION} (other motion for the same seeds); finish it with the "
            "rfworld that began it, or write a new corpus elsewhere"
        )
    render_cfg = cfg.render_config()
    check_device(device)
    devices = render_devices(device, render_workers)
    if sim_keypoint_names() != KEYPOINT_NAMES:
        raise AssertionError("simulator keypoints differ from the corpus schema")
    plan = plan_sequences(cfg)
    rooms = [make_room(cfg, i) for i in range(cfg.rooms)]
    identities = [draw_identity(s, cfg.seed) for s in range(cfg.subjects)]
    materials = MaterialTable()
    header = {
        "generator": {
            "package": "rfworld",
            "version": rfworld.__version__,
            "git_commit": _git_commit(),
        },
        "config": config_record,
        "timeline_version": TIMELINE_VERSION,
        "seed": cfg.seed,
        "radar": radar.to_dict(),
        "render": render_cfg.to_dict(),
        "materials": materials.to_dict(),
        "grids": radar.grids.to_dict(),
        "keypoint_names": list(KEYPOINT_NAMES),
        "skeleton_edges": [list(e) for e in SKELETON_EDGES],
        "action_classes": list(ACTION_CLASSES),
        "identities": [i.to_dict() for i in identities],
        "rooms": [_room_record(r) for r in rooms],
    }
    writer = CorpusWriter(out_dir, header)
    todo = [p for p in plan if not writer.is_done(p.sequence_id)]
    writer.start()
    frames_done, t0 = 0, time.perf_counter()
    bar = tqdm(total=len(todo), desc="sequences", unit="seq", disable=not progress)
    if executor == "ray":
        made = (
            write_entry(out_dir, seq, list(item.subjects), item.room, cfg.storage)
            for item, seq in _ray_sequences(cfg, todo, device, address)
        )
    else:
        made = _local_sequences(cfg, todo, rooms, identities, devices, workers, Path(out_dir))
    for entry in made:
        writer.record(entry)
        frames_done += entry["frames"]
        bar.update(1)
        bar.set_postfix(frames_per_s=f"{frames_done / (time.perf_counter() - t0):.1f}")
    bar.close()
    entries = [
        {"id": p.sequence_id, "subjects": list(p.subjects), "room_index": p.room} for p in plan
    ]
    writer.finish(make_splits(entries, cfg.subjects, cfg.rooms, cfg.seed))
    return Path(out_dir)
