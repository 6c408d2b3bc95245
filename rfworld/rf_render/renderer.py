"""The renderer: a static room built once, bodies refitted per frame, heatmap pairs out.

Typical use::

    renderer = Renderer(radar_preset("lowres"), room_mesh, radar_pose, device="cpu")
    maps = renderer.render(bodies, seed=3)   # Heatmaps with [T, depth, azimuth] and [T, depth, elevation]

Several rooms (each with its radar pose) can share one renderer, and sequences in different rooms
then share launches::

    renderer = Renderer(radar, [room_a, room_b], [pose_a, pose_b], device="cuda")
    maps_a, maps_b = renderer.render_jobs([RenderJob(bodies_a, room=0), RenderJob(bodies_b, room=1)])
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import warp as wp

from rfworld.errors import InputError
from rfworld.rf_render.grid import PolarGrid, polar_grid
from rfworld.rf_render.heatmap import WINDOWS, Beamformer, window
from rfworld.rf_render.imaging import (
    DeviceImager,
    chirp_mean_power,
    complex_array,
    fft_rows,
    take_samples,
    upload_tables,
)
from rfworld.rf_render.kernels import set_kernel_options
from rfworld.rf_render.kernels.geometry import (
    FIELD_CORNERS,
    MAX_BODY_BOXES,
    Materials,
    Scene,
    build_mesh,
    face_areas,
)
from rfworld.rf_render.kernels.paths import (
    TRACE_BLOCK,
    PathHead,
    PathSlots,
    Tracing,
    list_pairs,
    trace_first,
    trace_paths,
    trace_sequences,
)
from rfworld.rf_render.kernels.reuse import (
    FLAG_BLOCK,
    every_ray,
    flag_body_rays,
    flag_rays,
    gather_items,
    item_kinds,
    list_flagged,
)
from rfworld.rf_render.kernels.synthesis import (
    bin_delays,
    bin_listed,
    copy_static_bins,
    delay_binning,
    synthesize_if,
    synthesize_if_by_antenna,
)
from rfworld.rf_render.materials import MaterialTable
from rfworld.rf_render.radar import RadarConfig
from rfworld.rf_render.scene import BodySequence, RadarPose, TriangleMesh

SYNTHESES = ("binned", "exact")
"""IF synthesis: ``exact`` sums every vertex into every IF sample of every channel; ``binned``
histograms each channel's exact delays into M = BIN_OVERSAMPLING x samples bins and gets the IF by an
inverse FFT (phase error at most pi / (2 BIN_OVERSAMPLING) rad at the chirp's ends; far cheaper)."""

BIN_OVERSAMPLING = 32
"""Delay bins per IF sample in binned synthesis."""

VIEWS = ("horizontal", "vertical")

PHASE_NOISE_STEPS = 16
"""Delays at which the residual phase noise is tabulated, over the IF band's longest delay."""


BODY_BOX_MARGIN_RAD = 0.01
"""[rad] widening of the bodies' angular box on each side: a triangle's edges bow outward of its
corners' azimuth and elevation by less than this for the bodies' few-centimetre triangles."""

BODY_BOX_GAP_RAD = 0.05
"""[rad] a gap in azimuth between body vertices at least this wide splits the bodies' box in two
(more than twice the margin, so boxes never overlap; a body's own triangles span far less)."""

BODY_TREES = "refit"
"""How each launch row's body BVH follows the bodies: "refit" (built over a sequence's first
frame, refitted per row) or "rebuild" (built afresh per launch; the same heatmaps, since no return
depends on the tree)."""

ITEM_ORDER = "kind"
"""The order of the rays a launch traces again (``RenderConfig.reuse_static``): "ray" (row after
row, ray after ray) or "kind" (stably sorted by the choice sequences each follows and by whether
it is a ray over the bodies' boxes, so a warp's threads take the same branches; the same
heatmaps, each ray's paths binned in another order)."""

TRACE_STEPS: str | None = None
"""How a launch traces the rays its bodies may change (``RenderConfig.reuse_static``): "ray" (a
thread per ray follows its choice sequences one after another, ``kernels.paths.trace_paths``),
"wavefront" (a thread per ray to its first vertex, then a thread per sequence to follow,
``kernels.paths.trace_first`` and ``kernels.paths.trace_sequences``: the same heatmaps, bit for bit) or None,
the wavefront on CUDA (it fills warps that a thread per ray left two-thirds idle) and a thread per
ray on the CPU (one thread: 100 lowres frames took 0.46 instead of 0.43 s as a wavefront)."""

BODY_TOPOLOGIES = 4
"""Body topologies (faces and vertex count) whose launch rows' meshes a renderer keeps between
calls; the least recently rendered is dropped beyond this."""

PART_BOX_MARGIN_M = 0.005
"""[m] widening on every side of the world boxes around the bodies' parts that decide which rays
of the room's paths without bodies are traced again (far above the rounding of a hit point)."""

MAX_PART_BOXES = 64
"""World boxes around the bodies' parts (connected pieces of their mesh) per row, at most; more
parts share boxes (consecutive parts in the mesh's order, so one person's parts go together)."""


@dataclass(frozen=True)
class RenderConfig:
    """Ray budget and options.

    Attributes:
      rays_azimuth: primary rays across the azimuth field of view.
      rays_elevation: primary rays across the elevation field of view.
      body_rays_azimuth, body_rays_elevation: more primary rays, body_rays_azimuth x
        body_rays_elevation of them over the bodies in each frame (0: none): over the angular
        boxes of the groups of bodies apart in azimuth (up to ``kernels.geometry.MAX_BODY_BOXES``; one box
        for one person), spread at one density, each box's grid shaped like the box. Paths that
        start on a body are counted from these rays, all others from the field of view's. The
        bodies' returns, which vary over the smallest scales, converge as these grow, at a
        fraction of the cost of as many rays over the whole field of view.
      add_noise: add thermal receiver noise (from the radar's noise figure).
      frames_per_launch: frames traced in one launch (each with all its chirps). The device holds,
        per ray and row (a frame's chirp) of a launch, 2^(K-1) K path slots of 24 B and a query
        count of 4 B: at K = 2 about 100 B.
      bounces: scattering vertices per path, K (1: direct returns only; each vertex reflects or
        transmits, so K = 2 adds wall-body multipath and what lies behind walls and furniture).
      range_window: taper of the range FFT (``heatmap.WINDOWS``).
      array_window: taper of each view's sum over elements (``heatmap.WINDOWS``).
      synthesis: IF synthesis, one of ``SYNTHESES``.
      doppler: also output range-angle-Doppler power (radars with several chirps per frame).
      doppler_window: taper over the chirps of a frame (``heatmap.WINDOWS``).
      polar: also output heatmaps on polar (range x angle) grids.
      polar_range_bins: rows (range bins) of the polar grids (0: as many as the Cartesian
        grid has depth rows).
      complex_field: also output each view's beamformed complex field (the phase that
        vital-sign and Doppler methods read).
      deterministic: make the float atomics of binned synthesis run-to-run deterministic on CUDA
        (Warp's ``DeterministicMode.RUN_TO_RUN`` for the kernel modules, for every renderer of the
        process from then on; slower). The CPU backend is single-threaded and always deterministic;
        without this option CUDA results vary in the last bits between runs (the sum order of the
        atomics), and ``synthesis="exact"`` is deterministic on both.
      reuse_static: with binned synthesis, trace each room's paths without bodies once per
        sequence (per room and diffuse seed) and, per frame, trace again only the choice
        sequences of the field of view's rays that a body may change (one of the sequence's
        queried legs or visibility rays meets a box around a part of a body,
        ``PART_BOX_MARGIN_M`` wider; every sequence of a ray whose first leg does) and the rays
        over the bodies; the delay bins start from the room's and swap those sequences' paths
        without bodies for their paths with them. Every other sequence's queries would miss the
        bodies, so its paths are the same bit for bit; the heatmaps differ from a full trace only
        in the float32 sums' rounding (the swap). Each (room, seed) of a launch holds its grid
        rays' slots again, plus about 50 B per grid ray at K = 2 for the legs. Exact synthesis
        always traces every ray.
      fused_math: let the compiler fuse multiplies and adds into FMA instructions (Warp's
        ``fuse_fp``). The CUDA compiler does so and Warp's CPU backend does not, so CUDA heatmaps
        then differ from CPU ones in the last bits of every float32 step, which the phases carry
        to 3.6e-4 relative L2 in a frame (rfpose, an H200). Off by default, so CUDA
        follows the CPU's arithmetic (5.8e-6 there) for 5-6 % of the frame rate. The kernel modules
        are compiled as the last renderer made asks (every renderer of the process shares them).
    """

    rays_azimuth: int = 96
    rays_elevation: int = 64
    body_rays_azimuth: int = 0
    body_rays_elevation: int = 0
    add_noise: bool = True
    frames_per_launch: int = 16
    bounces: int = 2
    range_window: str = "hann"
    array_window: str = "hann"
    synthesis: str = "binned"
    doppler: bool = False
    doppler_window: str = "hann"
    polar: bool = False
    polar_range_bins: int = 0
    complex_field: bool = False
    deterministic: bool = False
    fused_math: bool = False
    reuse_static: bool = True

    def __post_init__(self):
        for name in ("rays_azimuth", "rays_elevation", "frames_per_launch"):
            if getattr(self, name) < 1:
                raise InputError(f"{name} must be >= 1 (got {getattr(self, name)})")
        body = (self.body_rays_azimuth, self.body_rays_elevation)
        if min(body) < 0 or (0 in body and max(body) > 0):
            raise InputError(
                f"body_rays_azimuth and body_rays_elevation must both be 0 or both >= 1 (got "
                f"{body[0]} and {body[1]})"
            )
        if self.polar_range_bins != 0 and self.polar_range_bins < 2:
            raise InputError(f"polar_range_bins must be 0 or >= 2 (got {self.polar_range_bins})")
        if not 1 <= self.bounces <= 4:
            raise InputError(f"bounces must be 1 to 4 (got {self.bounces})")
        if self.synthesis not in SYNTHESES:
            raise InputError(
                f"unknown synthesis {self.synthesis!r}; choose one of: {', '.join(SYNTHESES)}"
            )
        for name in ("range_window", "array_window", "doppler_window"):
            if getattr(self, name) not in WINDOWS:
                raise InputError(
                    f"unknown {name} {getattr(self, name)!r}; choose one of: {', '.join(WINDOWS)}"
                )

    @property
    def num_grid_rays(self) -> int:
        """Primary rays over the field of view."""
        return self.rays_azimuth * self.rays_elevation

    @property
    def num_rays(self) -> int:
        """Primary rays per frame: the field of view's and the bodies' box's."""
        return self.num_grid_rays + self.body_rays_azimuth * self.body_rays_elevation

    @property
    def slots_per_ray(self) -> int:
        """Recorded vertices per primary ray: K per choice sequence, 2^(K-1) sequences."""
        return self.bounces * 2 ** (self.bounces - 1)

    def to_dict(self) -> dict:
        return {
            "rays_azimuth": self.rays_azimuth,
            "rays_elevation": self.rays_elevation,
            "body_rays_azimuth": self.body_rays_azimuth,
            "body_rays_elevation": self.body_rays_elevation,
            "add_noise": self.add_noise,
            "bounces": self.bounces,
            "range_window": self.range_window,
            "array_window": self.array_window,
            "synthesis": self.synthesis,
            "doppler": self.doppler,
            "doppler_window": self.doppler_window,
            "polar": self.polar,
            "polar_range_bins": self.polar_range_bins,
            "complex_field": self.complex_field,
            "deterministic": self.deterministic,
            "fused_math": self.fused_math,
            "reuse_static": self.reuse_static,
        }


@dataclass(frozen=True)
class Heatmaps:
    """Rendered heatmap pairs.

    Attributes:
      horizontal: [num_frames, depth, azimuth] float32 power [W] per pixel.
      vertical: [num_frames, depth, elevation] float32 power [W] per pixel.
      fov_horizontal: [depth, azimuth] bool, True inside the field of view (power is 0 outside).
      fov_vertical: [depth, elevation] bool.
      doppler_horizontal: [num_frames, chirps, depth, azimuth] float32 power [W] per Doppler bin,
        bin ``chirps // 2`` at zero radial velocity, bin i at (i - chirps // 2) x the radar's
        ``velocity_resolution_mps`` (positive: moving away); None unless ``RenderConfig.doppler``.
      doppler_vertical: [num_frames, chirps, depth, elevation] likewise.
      polar_horizontal: [num_frames, range, azimuth angle] float32 power [W] on ``polar_grids[0]``;
        None unless ``RenderConfig.polar``.
      polar_vertical: [num_frames, range, elevation angle] on ``polar_grids[1]``.
      polar_grids: (horizontal, vertical) polar grids, or None.
      field_horizontal: [num_frames, depth, azimuth] complex64 beamformed field [sqrt(W)], the
        mean over the frame's chirps (|field|^2 is power: equal to ``horizontal`` for one chirp,
        at most it for several); None unless ``RenderConfig.complex_field``.
      field_vertical: [num_frames, depth, elevation] likewise.

    With several chirps per frame, ``horizontal`` and ``vertical`` are the mean power over them.
    """

    horizontal: np.ndarray
    vertical: np.ndarray
    fov_horizontal: np.ndarray
    fov_vertical: np.ndarray
    doppler_horizontal: np.ndarray | None = None
    doppler_vertical: np.ndarray | None = None
    polar_horizontal: np.ndarray | None = None
    polar_vertical: np.ndarray | None = None
    polar_grids: tuple[PolarGrid, PolarGrid] | None = None
    field_horizontal: np.ndarray | None = None
    field_vertical: np.ndarray | None = None


@dataclass(frozen=True)
class RenderJob:
    """One sequence for :meth:`Renderer.render_jobs`.

    Attributes:
      bodies: the people, world frame of the room, material ids from the renderer's table; None
        for an empty room.
      room: index of the room among the renderer's rooms.
      num_frames: frame count when ``bodies`` is None.
      seed: seed of the receiver noise and of the diffuse phases.
    """

    bodies: BodySequence | None
    room: int = 0
    num_frames: int | None = None
    seed: int = 0


@dataclass(frozen=True)
class _Segment:
    """Rows [lo, hi) of a launch hold rows [first_row, first_row + hi - lo) of job ``job``."""

    job: int
    lo: int
    hi: int
    first_row: int


def free_space_mesh(pose: RadarPose) -> TriangleMesh:
    """The stand-in for an empty room (free space): one triangle of zero area 1 m behind the
    radar, which no ray can hit, so the tracer's structures keep their shapes and only the bodies
    return."""
    behind = np.asarray(pose.position) - np.asarray(pose.rotation)[:, 1]  # against boresight
    at = np.repeat(behind.astype(np.float32)[None], 3, axis=0)
    return TriangleMesh(at, np.array([[0, 1, 2]], np.int32), np.zeros(1, np.int32))


def ray_cell_rad(radar: RadarConfig, config: RenderConfig) -> tuple[float, float]:
    """[rad] azimuth and elevation sides of a primary ray's cell over the field of view."""
    return (
        2 * radar.fov_azimuth_rad / config.rays_azimuth,
        2 * radar.fov_elevation_rad / config.rays_elevation,
    )


def ray_directions(
    radar: RadarConfig, config: RenderConfig, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stratified, jittered primary rays over the field of view: one per cell of an azimuth x
    elevation grid, at a uniform random place in it.

    Returns:
      directions [num_rays, 3] unit vectors in the radar frame; the solid angle [num_rays] [sr] of
      each ray's cell; and the way from each ray to its cell's centre [num_rays, 2] in cells
      (azimuth, elevation; each in [-0.5, 0.5]), for the cell integral of ``kernels.scattering.cell_sample``.
    """
    rng = np.random.default_rng([int(seed), 4099])
    na, ne = config.rays_azimuth, config.rays_elevation
    a_max, e_max = radar.fov_azimuth_rad, radar.fov_elevation_rad
    da, de = ray_cell_rad(radar, config)
    ia, ie = np.meshgrid(np.arange(na), np.arange(ne), indexing="ij")
    ja, je = rng.random(ia.shape), rng.random(ie.shape)
    az = -a_max + (ia + ja) * da
    el = -e_max + (ie + je) * de
    dirs = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)
    to_centre = np.stack([0.5 - ja, 0.5 - je], axis=-1)
    low = -e_max + ie * de
    omega = da * (np.sin(low + de) - np.sin(low))
    return dirs.reshape(-1, 3), omega.reshape(-1), to_centre.reshape(-1, 2)


def _init_warp() -> None:
    """Initialises Warp without its native 'no CUDA driver' line on stderr; :func:`check_device`
    reports a missing device itself, with the devices that exist."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def check_device(device: str):
    """The Warp device named ``device``.

    Raises:
      InputError: unknown name or a device this machine lacks (with the devices it has).
    """
    _init_warp()
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError):
        have = ", ".join(d.alias for d in wp.get_devices())
        raise InputError(f"--device {device}: not available here; choose one of: {have}") from None


class Renderer:
    """Renders heatmap pairs of bodies moving in static rooms.

    One launch traces ``frames_per_launch`` frames (times their chirps), each row with its own room
    and refitted body mesh, and synthesises all their IF samples; the host sees one copy in and one
    copy out per launch (with ``RenderConfig.reuse_static`` also the count of rays to trace again),
    never one per frame, prepares the next launch while the device works on this one, and reads a
    launch's heatmaps (copied, on CUDA into page-locked memory, behind its kernels) only once the
    next launch is queued, so the device need not wait for the host's read. With
    several rooms, :meth:`render_jobs` packs the frames of sequences in different rooms into the
    same launches; every sequence's heatmaps are the same as when it is rendered alone.

    Args:
      radar: the radar configuration.
      room: static room mesh (world frame) with material ids from ``materials``, or a sequence of
        them (each in its own world frame); a mesh without faces is free space.
      pose: the radar's pose in the world, or one per room.
      config: ray budget and options.
      materials: material table the mesh ids refer to.
      device: Warp device, ``"cpu"`` or ``"cuda"`` / ``"cuda:N"``.
      seed: seed of the ray jitter (fixed for the renderer's life, so static clutter is static).

    Raises:
      InputError: a room reaches beyond the radar's maximum range, rooms and poses of different
        counts, an unknown device, Doppler output from a one-chirp radar, or phase noise with binned
        synthesis.
    """

    def __init__(
        self,
        radar: RadarConfig,
        room: TriangleMesh | Sequence[TriangleMesh],
        pose: RadarPose | Sequence[RadarPose],
        config: RenderConfig | None = None,
        materials: MaterialTable | None = None,
        device: str = "cpu",
        seed: int = 0,
    ):
        self.radar = radar
        self.config = cfg = config or RenderConfig()
        self.materials = materials or MaterialTable()
        rooms = [room] if isinstance(room, TriangleMesh) else list(room)
        poses = [pose] if isinstance(pose, RadarPose) else list(pose)
        if not rooms or len(rooms) != len(poses):
            raise InputError(
                f"renderer: {len(rooms)} rooms and {len(poses)} radar poses; give one pose per room"
            )
        rooms = [
            free_space_mesh(p) if len(m.faces) == 0 else m
            for m, p in zip(rooms, poses, strict=True)
        ]
        self.pose = poses[0]
        self.poses = tuple(poses)
        self.device = check_device(device)
        for k, (mesh, p) in enumerate(zip(rooms, poses, strict=True)):
            farthest = float(np.linalg.norm(p.to_radar(mesh.vertices), axis=1).max())
            if farthest > radar.max_range_m:
                raise InputError(
                    f"radar {radar.name}: maximum range {radar.max_range_m:.2f} m is shorter than "
                    f"room {k}, which reaches {farthest:.2f} m from the radar"
                )
            if mesh.material_ids.max(initial=0) >= len(self.materials.materials):
                raise InputError(f"room {k}: material ids exceed the material table")
        if cfg.doppler and radar.chirps_per_frame < 2:
            raise InputError(
                f"Doppler output needs chirps_per_frame >= 2 (radar {radar.name} has "
                f"{radar.chirps_per_frame})"
            )
        if radar.phase_noise_linewidth_hz > 0 and cfg.synthesis != "exact":
            raise InputError("phase noise needs synthesis 'exact' (binned synthesis has none)")
        dev = self.device
        set_kernel_options({"fuse_fp": cfg.fused_math})  # a change recompiles
        if cfg.deterministic:
            set_kernel_options(
                {
                    "deterministic": wp.DeterministicMode.RUN_TO_RUN,
                    "deterministic_max_records": max(1, radar.num_channels("horizontal") * 2),
                }
            )
        self._rooms = [
            build_mesh(
                wp.array(m.vertices.astype(np.float32), dtype=wp.vec3, device=dev),
                wp.array(m.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev),
            )
            for m in rooms
        ]
        areas = []
        for mesh in self._rooms:
            area = wp.zeros((1, mesh.indices.shape[0] // 3), dtype=float, device=dev)
            wp.launch(
                face_areas,
                dim=area.shape,
                inputs=[mesh.points.reshape((1, -1)), mesh.indices],
                outputs=[area],
                device=dev,
            )
            areas.append(area.numpy()[0])
        counts = [len(m.faces) for m in rooms]
        self._room_face_offset = wp.array(np.cumsum([0] + counts[:-1]), dtype=wp.int32, device=dev)
        self._room_material = wp.array(
            np.concatenate([m.material_ids for m in rooms]).astype(np.int32), device=dev
        )
        self._room_area = wp.array(np.concatenate(areas), dtype=float, device=dev)
        self._field_corners = wp.array(FIELD_CORNERS, dtype=wp.int32, device=dev)
        dirs, omega, to_centre = ray_directions(radar, cfg, seed)
        self._dirs = wp.array(
            np.stack([(dirs @ p.rotation.T).astype(np.float32) for p in poses]),
            dtype=wp.vec3,
            device=dev,
        )
        self._omega = wp.array(omega.astype(np.float32), device=dev)
        self._to_centre = wp.array(to_centre.astype(np.float32), dtype=wp.vec2, device=dev)
        self._cell_rad = ray_cell_rad(radar, cfg)
        body_rays = cfg.num_rays - cfg.num_grid_rays
        jitter = np.random.default_rng([int(seed), 8191]).random((max(body_rays, 1), 2))
        self._body_jitter = wp.array(jitter.astype(np.float32), dtype=wp.vec2, device=dev)
        rotations = np.stack([np.asarray(p.rotation, np.float64) for p in poses])
        self._boresights = wp.array(
            rotations[:, :, 1].astype(np.float32), dtype=wp.vec3, device=dev
        )
        self._radar_rotations = wp.array(rotations.astype(np.float32), dtype=wp.mat33, device=dev)
        self._radar_positions = wp.array(
            np.stack([np.asarray(p.position, np.float64) for p in poses]).astype(np.float32),
            dtype=wp.vec3,
            device=dev,
        )
        band = self.materials.at(radar.center_frequency_hz)
        mats = Materials()
        mats.reflection = wp.array([m.reflection_amplitude for m in band], dtype=float, device=dev)
        mats.transmission = wp.array(
            [m.interface_transmission for m in band], dtype=float, device=dev
        )
        mats.attenuation = wp.array(
            [min(m.attenuation_per_m, 1e30) for m in band], dtype=float, device=dev
        )
        mats.diffuse = wp.array([m.diffuse_fraction for m in band], dtype=float, device=dev)
        self._materials = mats
        # The tracer starts rays at each room's transmitter (world frame) and records vertices in
        # the radar frame, where the IF kernels measure every channel's delays.
        tx, rx = _channels_m(radar)
        origin = np.asarray(radar.tx_position_m, np.float64)
        self._origins = wp.array(
            np.stack([p.to_world(origin) for p in poses]).astype(np.float32),
            dtype=wp.vec3,
            device=dev,
        )
        self._origin = wp.vec3(*origin.astype(np.float32))
        self._tx = wp.array(tx.astype(np.float32), dtype=wp.vec3, device=dev)
        self._rx = wp.array(rx.astype(np.float32), dtype=wp.vec3, device=dev)
        self._num_channels = len(rx)
        self._chirps = radar.chirps_per_frame
        self._rows = cfg.frames_per_launch * self._chirps
        n = cfg.num_rays * cfg.slots_per_ray
        b = self._rows
        self._hit_point = wp.zeros((b, n), dtype=wp.vec3, device=dev)
        self._hit_length = wp.zeros((b, n), dtype=float, device=dev)
        self._hit_amp = wp.zeros((b, n), dtype=wp.vec2, device=dev)
        self._queries = wp.zeros((b, cfg.num_rays), dtype=wp.int32, device=dev)
        self._traced_rows = 0
        self._traced_rays = 0
        self._reuse = cfg.reuse_static and cfg.synthesis == "binned"
        self._no_items = wp.zeros(0, dtype=wp.vec3i, device=dev)
        self._no_legs = wp.zeros((0, 1), dtype=wp.vec3, device=dev)
        self._no_mask = wp.zeros((0, 1), dtype=wp.vec2i, device=dev)
        # Where the tracer writes the rows' paths (fixed arrays, so the struct is built once).
        self._row_slots = self._slots(
            self._hit_point, self._hit_length, self._hit_amp, self._queries
        )
        self._static = None  # arrays of the traces without bodies, allocated on first use
        self._trees = {}  # body topology -> its points, indices and launch rows' meshes
        self._staging = {}  # host copies of two launches' heatmaps (page-locked on CUDA)
        if self._reuse:
            self._flags = wp.zeros(b * cfg.num_rays, dtype=wp.int32, device=dev)
            self._sequences = wp.zeros(b * cfg.num_rays, dtype=wp.int32, device=dev)
            self._offsets = wp.zeros(b * cfg.num_rays, dtype=wp.int32, device=dev)
            self._items = wp.zeros(b * cfg.num_rays, dtype=wp.vec3i, device=dev)
            self._listed = self._items  # the items in the order traced
            self._sort = None  # ITEM_ORDER "kind"'s arrays, allocated on first use
            self._steps = None  # the wavefront's arrays, allocated on first use
            # The traced rays' slots, ray i of row 0: the same memory as the rows' slots.
            self._compact = [a.reshape((1, b * n)) for a in (self._hit_point, self._hit_length)]
            self._compact.append(self._hit_amp.reshape((1, b * n)))
            self._compact_slots = self._slots(*self._compact, self._queries)
        self._iq = wp.zeros((b, self._num_channels, radar.num_samples), dtype=wp.vec2, device=dev)
        if cfg.synthesis == "binned":
            self._bins = wp.zeros(
                (b, self._num_channels, BIN_OVERSAMPLING * radar.num_samples),
                dtype=wp.vec2,
                device=dev,
            )
            # The inputs of binned synthesis besides the paths.
            self._binning = delay_binning(
                cfg.bounces,
                self._origin,
                self._tx,
                self._rx,
                radar.start_frequency_hz,
                radar.slope_hz_per_s,
                (radar.num_samples - 1) / 2 / radar.sample_rate_hz,
                radar.sample_rate_hz / (self._bins.shape[2] * radar.slope_hz_per_s),
            )
        self._no_phase_noise = wp.zeros((1, 1, 2), dtype=float, device=dev)
        self.beamformer = Beamformer(radar, cfg.range_window, cfg.array_window)
        self.imager = DeviceImager(self.beamformer, b, self._num_channels, dev)
        tables = {("cartesian", v): self.beamformer.tables[v] for v in VIEWS}
        self.polar_grids = None
        if cfg.polar:
            self.polar_grids = (
                polar_grid(radar.grids.horizontal, radar.fov_azimuth_rad, cfg.polar_range_bins),
                polar_grid(radar.grids.vertical, radar.fov_elevation_rad, cfg.polar_range_bins),
            )
            for g in self.polar_grids:
                tables["polar", g.view] = self.beamformer.tables_for(g.pixel_points_m(), g.view)
        self._tables = {key: upload_tables(t, dev) for key, t in tables.items()}
        self._fields = {
            key: wp.zeros((b, t.num_pixels), dtype=wp.vec2, device=dev)
            for key, t in self._tables.items()
        }
        self._powers = {
            key: wp.zeros((cfg.frames_per_launch, t.num_pixels), dtype=float, device=dev)
            for key, t in self._tables.items()
        }
        lam = radar.wavelength_m
        self._specular_scale = float(np.sqrt(radar.tx_power_w) / (4 * np.pi))
        self._diffuse_scale = float(np.sqrt(radar.tx_power_w * lam**2 / (4 * np.pi) ** 3))

    def _phase_noise(self, rng: np.random.Generator, count: int) -> tuple[wp.array, float]:
        """Per-row residual phase noise table [count, samples, steps + 1] [rad] and its delay
        step [s]: phi(t_n) - phi(t_n - m step) of a Wiener phase with the radar's linewidth (the
        increments before each sample drawn afresh, exact for delays below one sample period)."""
        radar = self.radar
        if radar.phase_noise_linewidth_hz <= 0:
            return self._no_phase_noise, 0.0
        step = radar.sample_rate_hz / radar.slope_hz_per_s / PHASE_NOISE_STEPS
        sigma = np.sqrt(2 * np.pi * radar.phase_noise_linewidth_hz * step)
        incr = sigma * rng.standard_normal((count, radar.num_samples, PHASE_NOISE_STEPS))
        table = np.concatenate([np.zeros(incr.shape[:2] + (1,)), np.cumsum(incr, axis=2)], axis=2)
        return wp.array(table.astype(np.float32), device=self.device), float(step)

    def _synthesize(self, count: int, segments: list[_Segment], streams: list[tuple]):
        """Leaves the IF [count, channels, samples] of the first ``count`` traced rows, with
        thermal noise when the config adds it, in ``self._iq`` on the device. Each segment's noise
        is indexed by its rows in its own sequence and seeded by that job's ``streams`` entry
        (generator, diffuse salt, noise seed)."""
        radar = self.radar
        paths = [self._hit_point, self._hit_length, self._hit_amp, self.config.bounces]
        geometry = [
            self._origin,
            self._tx,
            self._rx,
            radar.start_frequency_hz,
            radar.slope_hz_per_s,
        ]
        source = self._iq
        if self.config.synthesis == "binned":
            binning = self._binning
            if self._reuse:
                st, cfg = self._static, self.config
                wp.launch(
                    copy_static_bins,
                    dim=(count, *self._bins.shape[1:]),
                    inputs=[self._row_cache, st["bins"]],
                    outputs=[self._bins],
                    device=self.device,
                )
                if self._traced_rays:
                    wp.launch(
                        bin_listed,
                        dim=(self._traced_rays, cfg.slots_per_ray),
                        inputs=[
                            self._listed,
                            *self._compact,
                            self._row_cache,
                            cfg.num_grid_rays,
                            st["point"],
                            st["length"],
                            st["amp"],
                            cfg.slots_per_ray,
                            binning,
                        ],
                        outputs=[self._bins],
                        device=self.device,
                    )
            else:
                self._bins.zero_()
                wp.launch(
                    bin_delays,
                    dim=(count, self._hit_amp.shape[1]),
                    inputs=[*paths[:3], binning],
                    outputs=[self._bins],
                    device=self.device,
                )
            bins = self._bins
            fft_rows(bins.reshape((bins.shape[0] * bins.shape[1], bins.shape[2])), inverse=True)
            source = bins
        else:
            tables = [self._phase_noise(streams[g.job][0], g.hi - g.lo) for g in segments]
            tau_step = tables[0][1]
            noise = tables[0][0]
            if tau_step > 0.0 and len(tables) > 1:
                noise = wp.array(
                    np.concatenate([t.numpy() for t, _ in tables]), dtype=float, device=self.device
                )
            tail = [*geometry, 1.0 / radar.sample_rate_hz, noise, tau_step]
            self._iq.zero_()
            if self.device.is_cpu:
                kernel, dim = synthesize_if_by_antenna, (count, self._num_channels)
            else:
                kernel, dim = synthesize_if, (count, self._num_channels, radar.num_samples)
            wp.launch(
                kernel, dim=dim, inputs=[*paths, *tail], outputs=[self._iq], device=self.device
            )
        sigma = np.sqrt(radar.noise_power_w / 2) if self.config.add_noise else 0.0
        for g in segments:
            wp.launch(
                take_samples,
                dim=(g.hi - g.lo, self._num_channels, radar.num_samples),
                inputs=[source[g.lo : g.hi], g.first_row, float(sigma), streams[g.job][2]],
                outputs=[self._iq[g.lo : g.hi]],
                device=self.device,
            )

    def _static_begin(self, scene: Scene, capacity: int) -> None:
        """Makes room for the traces without bodies of ``capacity`` (room, diffuse salt) keys
        over ``scene``'s rooms, and forgets the keys traced before (each :meth:`render_jobs` call
        traces its own)."""
        cfg, dev = self.config, self.device
        st = self._static
        if st is None or st["capacity"] < capacity:
            grid = cfg.num_grid_rays
            n = grid * cfg.slots_per_ray
            legs = 1 + 2 ** (cfg.bounces - 1) * (cfg.bounces - 1)
            st = self._static = {
                "capacity": capacity,
                "point": wp.zeros((capacity, n), dtype=wp.vec3, device=dev),
                "length": wp.zeros((capacity, n), dtype=float, device=dev),
                "amp": wp.zeros((capacity, n), dtype=wp.vec2, device=dev),
                "queries": wp.zeros((capacity, grid), dtype=wp.int32, device=dev),
                "legs": wp.zeros((capacity, grid * legs), dtype=wp.vec3, device=dev),
                "mask": wp.zeros((capacity, grid), dtype=wp.vec2i, device=dev),
                "bins": wp.zeros((capacity, *self._bins.shape[1:]), dtype=wp.vec2, device=dev),
                "box": wp.zeros((capacity, MAX_BODY_BOXES), dtype=wp.vec4, device=dev),
                "grid": wp.zeros((capacity, MAX_BODY_BOXES), dtype=wp.vec3i, device=dev),
                "salt": wp.zeros(capacity, dtype=wp.int32, device=dev),
                "parts": (
                    wp.zeros(capacity, dtype=wp.int32, device=dev),
                    wp.zeros((capacity, 1), dtype=wp.vec3, device=dev),
                    wp.zeros((capacity, 1), dtype=wp.vec3, device=dev),
                ),
            }
            empty = Scene()
            empty.row_room = wp.zeros(capacity, dtype=wp.int32, device=dev)
            empty.bodies = wp.zeros(capacity, dtype=wp.uint64, device=dev)
            empty.row_meshes = wp.ones(capacity, dtype=wp.int32, device=dev)
            empty.body_face_offset = wp.zeros(capacity, dtype=wp.int32, device=dev)
            empty.body_material = wp.zeros(1, dtype=wp.int32, device=dev)
            empty.body_reflectivity = wp.ones(1, dtype=float, device=dev)
            empty.body_area = wp.zeros((capacity, 1), dtype=float, device=dev)
            st["scene"] = empty
        empty = st["scene"]
        empty.rooms = scene.rooms
        empty.room_face_offset = scene.room_face_offset
        empty.room_material = scene.room_material
        empty.room_area = scene.room_area
        empty.field_corners = scene.field_corners
        st["keys"] = [None] * st["capacity"]
        st["used"] = [-1] * st["capacity"]
        st["launch"] = 0
        st["queries_made"] = []  # per room trace, its queries summed on the device

    def _static_rows(self, keys: list[tuple[int, int]]) -> list[int]:
        """The slot of the trace without bodies of each (room, diffuse salt) in ``keys`` (those of
        one launch), tracing those not held (in the least recently used slots of keys the launch
        does not need)."""
        st, cfg, dev = self._static, self.config, self.device
        st["launch"] += 1
        needed = list(dict.fromkeys(keys))
        new = []
        for key in needed:
            if key not in st["keys"]:
                free = [k for k in range(st["capacity"]) if st["keys"][k] not in needed]
                slot = min(free, key=lambda k: st["used"][k])
                st["keys"][slot] = key
                new.append(slot)
            st["used"][st["keys"].index(key)] = st["launch"]
        if new:
            rooms = np.array([k[0] if k else 0 for k in st["keys"]], np.int32)
            salts = np.array([k[1] if k else 0 for k in st["keys"]], np.int32)
            st["scene"].row_room.assign(rooms)
            st["salt"].assign(salts)
            grid = cfg.num_grid_rays
            every = 2 ** (2 ** (cfg.bounces - 1)) - 1  # every choice sequence
            # Every ray of the new slots, listed on the device (listing 786k on the host took 10
            # to 20 ms on a 2-core CPU, the card idle). The launch's own list is written after this
            # trace in the stream's order, so its array can hold them.
            items = self._items[: len(new) * grid]
            slots = wp.array(np.array(new, np.int32), dtype=wp.int32, device=dev)
            wp.launch(
                every_ray, dim=len(items), inputs=[slots, grid, every], outputs=[items], device=dev
            )
            wp.launch(
                trace_paths,
                block_dim=TRACE_BLOCK,
                dim=len(items),
                inputs=[
                    *self._trace_inputs(
                        st["scene"], st["box"], st["grid"], st["parts"], st["salt"]
                    ),
                    items,
                    0,
                ],
                outputs=[
                    self._slots(
                        *(st[k] for k in ("point", "length", "amp", "queries", "legs", "mask"))
                    )
                ],
                device=dev,
            )
            binning = self._binning
            for slot in new:
                # Its queries summed on the device (a prefix sum's last entry): no wait here.
                scan = self._offsets[:grid]
                wp.utils.array_scan(st["queries"][slot], scan, inclusive=True)
                total = wp.zeros(1, dtype=wp.int32, device=dev)
                wp.copy(total, scan, src_offset=grid - 1, count=1)
                st["queries_made"].append(total)
                one = slice(slot, slot + 1)
                st["bins"][one].zero_()
                wp.launch(
                    bin_delays,
                    dim=(1, st["amp"].shape[1]),
                    inputs=[st["point"][one], st["length"][one], st["amp"][one], binning],
                    outputs=[st["bins"][one]],
                    device=dev,
                )
        return [st["keys"].index(key) for key in keys]

    def _trace_changed(
        self, inputs: list, count: int, row_room, part_count, part_lo, part_hi, body_rays
    ):
        """Traces, in the launch's first ``count`` rows, the rays their bodies may change
        (``kernels.reuse.flag_rays`` and ``kernels.reuse.flag_body_rays``; ``body_rays`` its rows' boxes of
        bodies, ray grids and the rays' jitter), into ray after ray of the compact slots."""
        cfg, dev, st = self.config, self.device, self._static
        rays = cfg.num_rays
        n = count * rays
        parts = [row_room, self._origins, part_count, part_lo, part_hi]
        wp.launch(
            flag_rays,
            dim=(-(-cfg.num_grid_rays // FLAG_BLOCK), count, FLAG_BLOCK),
            inputs=[
                self._row_cache,
                *parts,
                cfg.bounces,
                st["legs"],
                st["mask"],
                cfg.num_grid_rays,
            ],
            outputs=[self._flags, self._sequences],
            device=dev,
        )
        if rays > cfg.num_grid_rays:
            wp.launch(
                flag_body_rays,
                dim=(count, rays - cfg.num_grid_rays),
                inputs=[
                    *parts,
                    cfg.num_grid_rays,
                    *body_rays,
                    self._radar_rotations,
                    self.radar.max_range_m * 2,
                    cfg.bounces,
                ],
                outputs=[self._flags, self._sequences],
                device=dev,
            )
        wp.utils.array_scan(self._flags[:n], self._offsets[:n], inclusive=True)
        total = int(self._offsets[n - 1 : n].numpy()[0])
        wp.launch(
            list_flagged,
            dim=n,
            inputs=[self._flags, self._sequences, self._offsets, rays],
            outputs=[self._items],
            device=dev,
        )
        self._queries.zero_()
        self._traced_rays = total
        self._listed = self._items
        if total and ITEM_ORDER == "kind":
            self._listed = self._sort_items(total)
        steps = TRACE_STEPS or ("wavefront" if dev.is_cuda else "ray")
        if total and steps == "wavefront":
            self._trace_wavefront(inputs, total)
        elif total:
            wp.launch(
                trace_paths,
                block_dim=TRACE_BLOCK,
                dim=total,
                inputs=[*inputs, self._listed[:total], 1],
                outputs=[self._compact_slots],
                device=dev,
            )

    def _trace_wavefront(self, inputs: list, total: int) -> None:
        """Traces the ``total`` listed rays in two steps (TRACE_STEPS, "wavefront"): each ray to
        its first vertex (``kernels.paths.trace_first``), then each of its choice sequences to follow in
        a thread of its own (``kernels.paths.list_pairs``, ``kernels.paths.trace_sequences``), in arrays that
        grow as launches need (with a quarter to spare)."""
        dev = self.device
        codes = 2 ** (self.config.bounces - 1)
        if self._steps is None or len(self._steps["heads"]) < total:
            size = max(total + total // 4, 1024)
            self._steps = {
                "heads": wp.zeros(size, dtype=PathHead, device=dev),
                "flags": wp.zeros(size * codes, dtype=wp.int32, device=dev),
                "offsets": wp.zeros(size * codes, dtype=wp.int32, device=dev),
                "pairs": wp.zeros(size * codes, dtype=wp.vec2i, device=dev),
            }
        st, pairs = self._steps, total * codes
        items = [*inputs, self._listed[:total], 1]
        outputs = [self._compact_slots]
        wp.launch(
            trace_first,
            dim=total,
            inputs=items,
            outputs=[*outputs, st["heads"], st["flags"]],
            device=dev,
        )
        offsets = st["offsets"][:pairs]
        wp.utils.array_scan(st["flags"][:pairs], offsets, inclusive=True)
        wp.launch(
            list_pairs,
            dim=pairs,
            inputs=[st["flags"], offsets, total],
            outputs=[st["pairs"]],
            device=dev,
        )
        wp.launch(
            trace_sequences,
            block_dim=TRACE_BLOCK,
            dim=pairs,
            inputs=items,
            outputs=[*outputs, st["heads"], st["pairs"], offsets],
            device=dev,
        )

    def _sort_items(self, total: int) -> wp.array:
        """The first ``total`` items of the launch (``kernels.reuse.list_flagged``'s) sorted stably by
        their kind (``kernels.reuse.item_kinds``), in arrays that grow as launches need (with a quarter
        to spare, since the count varies from launch to launch)."""
        dev = self.device
        if self._sort is None or len(self._sort[2]) < total:
            size = max(total + total // 4, 1024)
            self._sort = (
                wp.zeros(2 * size, dtype=wp.int32, device=dev),  # radix_sort_pairs' scratch
                wp.zeros(2 * size, dtype=wp.int32, device=dev),
                wp.zeros(size, dtype=wp.vec3i, device=dev),
            )
        kinds, order, out = self._sort
        wp.launch(
            item_kinds,
            dim=total,
            inputs=[self._items, self.config.num_grid_rays],
            outputs=[kinds, order],
            device=dev,
        )
        wp.utils.radix_sort_pairs(kinds, order, total)
        wp.launch(gather_items, dim=total, inputs=[self._items, order], outputs=[out], device=dev)
        return out

    def static_queries(self) -> int:
        """Closest-hit queries of the traces without bodies in the last :meth:`render_jobs` call
        (0 without ``RenderConfig.reuse_static``)."""
        if self._static is None:
            return 0
        return sum(int(total.numpy()[0]) for total in self._static["queries_made"])

    def last_launch_traced_rays(self) -> np.ndarray:
        """[rows] rays traced per row of the last launch: all of them, or with
        ``RenderConfig.reuse_static`` those its bodies may change (the traces without bodies,
        once per room and sequence, not counted)."""
        rows, rays = self._traced_rows, self.config.num_rays
        if not self._reuse:
            return np.full(rows, rays, np.int64)
        return self._flags.numpy()[: rows * rays].reshape(rows, rays).sum(axis=1, dtype=np.int64)

    def last_launch_traced_sequences(self) -> np.ndarray:
        """[rows] choice sequences (2^(K-1) per ray) traced per row of the last launch: all of
        them, or with ``RenderConfig.reuse_static`` those of the traced rays their bodies may
        change."""
        rows, rays = self._traced_rows, self.config.num_rays
        if not self._reuse:
            return np.full(rows, rays * 2 ** (self.config.bounces - 1), np.int64)
        bits = self._sequences.numpy()[: rows * rays].reshape(rows, rays)
        return np.bitwise_count(bits).sum(axis=1, dtype=np.int64)

    def render(
        self,
        bodies: BodySequence | None,
        num_frames: int | None = None,
        seed: int = 0,
        room: int = 0,
    ) -> Heatmaps:
        """Renders every frame of ``bodies`` (or ``num_frames`` empty-room frames when None).

        Args:
          bodies: the people, world frame, material ids from the renderer's table.
          num_frames: frame count when ``bodies`` is None.
          seed: seed of the receiver noise and of the diffuse phases.
          room: which of the renderer's rooms.
        """
        return self.render_jobs([RenderJob(bodies, room, num_frames, seed)])[0]

    def render_jobs(self, jobs: Sequence[RenderJob]) -> list[Heatmaps]:
        """Renders several sequences (in any of the renderer's rooms) through shared launches;
        each result equals what :meth:`render` gives for that job alone.

        Raises:
          InputError: an empty job list, a room index out of range, or a job with neither bodies
            nor a positive frame count.
        """
        out = [{key: [] for key in ("cartesian", "doppler", "polar", "field")} for _ in jobs]
        fields = self.config.doppler or self.config.complex_field
        chirps = self._chirps
        taper = window(self.config.doppler_window, chirps)[None, :, None, None]
        kinds = ("cartesian", "polar") if self.config.polar else ("cartesian",)

        def collect(event, staged: dict, count: int, segments: list[_Segment]) -> None:
            """Appends one launch's heatmaps, from their host copies (done once ``event`` is, on
            CUDA), to their jobs' results."""
            if event is not None:
                wp.synchronize_event(event)
            for kind in kinds:
                maps = {}
                for v in VIEWS:
                    shape = self._tables[kind, v].shape
                    maps[v] = staged[kind, v][: count // chirps].reshape(-1, *shape).copy()
                    if kind == "cartesian" and fields:
                        f = _complex(staged["field", v][:count]).reshape(-1, chirps, *shape)
                    if kind == "cartesian" and self.config.doppler:
                        spectrum = np.fft.fftshift(np.fft.fft(f * taper, axis=1), axes=1)
                        maps["doppler", v] = _power(spectrum / taper.sum())
                    if kind == "cartesian" and self.config.complex_field:
                        maps["field", v] = f.mean(axis=1).astype(np.complex64)
                for g in segments:
                    frames = slice(g.lo // chirps, g.hi // chirps)
                    out[g.job][kind].append({v: maps[v][frames] for v in VIEWS})
                    for extra in ("doppler", "field"):
                        if (extra, "horizontal") in maps:
                            out[g.job][extra].append({v: maps[extra, v][frames] for v in VIEWS})

        # Each launch's heatmaps are copied to the host behind its kernels and read one launch
        # later, after the next launch's work is queued, so the card need not wait for the host's
        # read (the tracer's one sync per launch, for the count of rays to trace, comes after the
        # copy in the stream).
        pending = None
        for index, (count, segments) in enumerate(self._launches(jobs)):
            spectra = self.imager.spectra(self._iq, count)
            staged = {}
            for kind in kinds:
                for v in VIEWS:
                    tables, field = self._tables[kind, v], self._fields[kind, v]
                    self.imager.field(spectra, count, tables, field)
                    power = self._powers[kind, v]
                    wp.launch(
                        chirp_mean_power,
                        dim=(count // chirps, tables.num_pixels),
                        inputs=[field, chirps],
                        outputs=[power],
                        device=self.device,
                    )
                    staged[kind, v] = self._stage(index, (kind, v), power)
                    if kind == "cartesian" and fields:
                        staged["field", v] = self._stage(index, ("field", v), field)
            event = self.device.stream.record_event() if self.device.is_cuda else None
            if pending is not None:
                collect(*pending)
            pending = (event, staged, count, segments)
        if pending is not None:
            collect(*pending)

        def joined(job, key, view):
            parts = out[job][key]
            return np.concatenate([b[view] for b in parts]) if parts else None

        return [
            Heatmaps(
                horizontal=joined(k, "cartesian", "horizontal"),
                vertical=joined(k, "cartesian", "vertical"),
                fov_horizontal=self.beamformer.tables["horizontal"].fov.copy(),
                fov_vertical=self.beamformer.tables["vertical"].fov.copy(),
                doppler_horizontal=joined(k, "doppler", "horizontal"),
                doppler_vertical=joined(k, "doppler", "vertical"),
                polar_horizontal=joined(k, "polar", "horizontal"),
                polar_vertical=joined(k, "polar", "vertical"),
                polar_grids=self.polar_grids,
                field_horizontal=joined(k, "field", "horizontal"),
                field_vertical=joined(k, "field", "vertical"),
            )
            for k in range(len(jobs))
        ]

    def _stage(self, index: int, key, array: wp.array) -> np.ndarray:
        """A host copy of ``array`` queued behind the launch's work, into launch ``index``'s
        buffer of two (page-locked on CUDA, so the copy runs without the host), to read once the
        launch is done."""
        host = self._staging.get((index % 2, key))
        if host is None or host.shape != array.shape:
            host = self._staging[index % 2, key] = wp.empty(
                array.shape, dtype=array.dtype, device="cpu", pinned=self.device.is_cuda
            )
        wp.copy(host, array)
        return host.numpy()

    def last_launch_queries(self) -> np.ndarray:
        """[rows] closest-hit queries the tracer made per row (a frame, or a chirp with several
        per frame) of the last launch; each queries the room, then the row's bodies, as the bare
        query kernel of ``benchmarks/render.py``'s floor does once per ray."""
        return self._queries.numpy()[: self._traced_rows].sum(axis=1, dtype=np.int64)

    def if_samples(
        self,
        bodies: BodySequence | None,
        num_frames: int | None = None,
        seed: int = 0,
        room: int = 0,
    ) -> np.ndarray:
        """[frames, chirps, channels, samples] complex64 IF samples [sqrt(W)] (the horizontal
        view's channels, then the vertical view's), with noise when the config adds it."""
        return np.concatenate(list(self.if_batches(bodies, num_frames, seed, room)))

    def _row_vertices(self, bodies: BodySequence, first_row: int, count: int) -> np.ndarray:
        """[rows, vertices, 3] float32 body vertices [m] at each row's chirp start: frame f's
        vertices moved linearly toward frame f + 1's (or away from f - 1's at the end)."""
        rows = first_row + np.arange(count)
        frame, chirp = rows // self._chirps, rows % self._chirps
        v = bodies.vertices
        if self._chirps == 1 or len(v) == 1:
            return np.ascontiguousarray(v[frame], dtype=np.float32)
        nxt = np.minimum(frame + 1, len(v) - 1)
        prev = np.where(nxt == frame, frame - 1, frame)
        per_frame = v[nxt].astype(np.float64) - v[prev]
        t = (chirp * self.radar.chirp_period_s * self.radar.frame_rate_hz)[:, None, None]
        return (v[frame] + per_frame * t).astype(np.float32)

    def if_batches(
        self, bodies: BodySequence | None, num_frames: int | None, seed: int, room: int = 0
    ):
        """Yields [frames_per_launch (or fewer), chirps, channels, samples] complex64 IF samples."""
        for count, _ in self._launches([RenderJob(bodies, room, num_frames, seed)]):
            iq = _complex(self._iq.numpy()[:count])
            yield iq.reshape(count // self._chirps, self._chirps, *iq.shape[1:])

    def _body_boxes(self, vertices: np.ndarray, room: int) -> tuple[np.ndarray, np.ndarray]:
        """The boxes of bodies of each row and their ray grids, from the rows' body vertices
        [rows, vertices, 3] [m] (world frame).

        Returns:
          boxes [rows, MAX_BODY_BOXES, 4] float32 (azimuth from, elevation from, azimuth to,
          elevation to) [rad], seen from the room's transmitter in the radar frame: the extent of
          each group of vertices apart from the others by BODY_BOX_GAP_RAD or more in azimuth
          (the widest gaps where there are more groups than boxes), widened by
          BODY_BOX_MARGIN_RAD and clipped to the field of view; zeros for no box. And grids
          [rows, MAX_BODY_BOXES, 3] int32 (rays across azimuth, across elevation, first ray):
          the config's body rays shared in proportion to the boxes' solid angles, each grid's
          cells about square.
        """
        pose = self.poses[room]
        origin = pose.to_world(np.asarray(self.radar.tx_position_m, np.float64))
        local = (vertices.astype(np.float64) - origin) @ np.asarray(pose.rotation, np.float64)
        azimuth = np.arctan2(local[..., 0], local[..., 1])
        elevation = np.arctan2(local[..., 2], np.hypot(local[..., 0], local[..., 1]))
        a_max, e_max = self.radar.fov_azimuth_rad, self.radar.fov_elevation_rad
        cfg, m = self.config, BODY_BOX_MARGIN_RAD
        total = cfg.num_rays - cfg.num_grid_rays
        rows = len(vertices)
        boxes = np.zeros((rows, MAX_BODY_BOXES, 4), np.float64)
        grids = np.zeros((rows, MAX_BODY_BOXES, 3), np.int32)
        for row in range(rows):
            order = np.argsort(azimuth[row])
            az, el = azimuth[row][order], elevation[row][order]
            gaps = np.diff(az)
            cuts = np.flatnonzero(gaps >= BODY_BOX_GAP_RAD)
            cuts = np.sort(cuts[np.argsort(-gaps[cuts])][: MAX_BODY_BOXES - 1])
            found = []
            for part_az, part_el in zip(
                np.split(az, cuts + 1), np.split(el, cuts + 1), strict=True
            ):
                lo_a, hi_a = max(part_az[0] - m, -a_max), min(part_az[-1] + m, a_max)
                lo_e, hi_e = max(part_el.min() - m, -e_max), min(part_el.max() + m, e_max)
                if hi_a > lo_a and hi_e > lo_e:
                    found.append((lo_a, lo_e, hi_a, hi_e))
            if not found:
                continue
            box = np.array(found)
            solid = (box[:, 2] - box[:, 0]) * (np.sin(box[:, 3]) - np.sin(box[:, 1]))
            first = 0
            for k, (b, omega) in enumerate(zip(box, solid, strict=True)):
                share = int(total * omega / solid.sum())
                across = (b[2] - b[0]) * np.cos(0.5 * (b[1] + b[3]))
                n_az = int(np.clip(round(np.sqrt(share * across / (b[3] - b[1]))), 1, share or 1))
                n_el = share // n_az
                boxes[row, k] = b
                grids[row, k] = (n_az, n_el, first)
                first += n_az * n_el
        return boxes.astype(np.float32), grids

    def _body_trees(self, body: BodySequence) -> dict:
        """The points [rows, vertices] (vec3), face indices, meshes {launch row: mesh} and parts
        (:func:`_mesh_parts`) of ``body``'s topology (its faces and vertex count), kept across
        calls for the last BODY_TOPOLOGIES topologies: a corpus's sequences with the same people
        share one body mesh, so its launch rows' trees are built once per renderer, then only
        refitted."""
        key = _topology(body.faces, body.vertices.shape[1])
        entry = self._trees.pop(key, None)
        if entry is None:
            while len(self._trees) >= BODY_TOPOLOGIES:
                self._trees.pop(next(iter(self._trees)))  # the least recently used
            dev, b = self.device, self._rows
            points = wp.zeros((b, body.vertices.shape[1]), dtype=wp.vec3, device=dev)
            points.assign(self._row_vertices(body, 0, 1).repeat(b, axis=0))
            indices = wp.array(body.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev)
            parts = _mesh_parts(body.faces, body.vertices.shape[1])
            entry = {"points": points, "indices": indices, "meshes": {}, "parts": parts}
        self._trees[key] = entry
        return entry

    def _job_rows(self, jobs: Sequence[RenderJob]) -> list[int]:
        """Rows (frames x chirps) of each job, after checking the jobs."""
        if not jobs:
            raise InputError("render needs at least one job")
        rows = []
        for job in jobs:
            if not 0 <= job.room < len(self._rooms):
                raise InputError(
                    f"render: room {job.room} out of range; the renderer has rooms 0 to "
                    f"{len(self._rooms) - 1}"
                )
            if job.bodies is None:
                if not job.num_frames or job.num_frames < 1:
                    raise InputError("render needs bodies or a positive num_frames")
                rows.append(int(job.num_frames) * self._chirps)
            else:
                rows.append(job.bodies.num_frames * self._chirps)
        return rows

    def _launches(self, jobs: Sequence[RenderJob]):
        """Traces and synthesises launch after launch, the jobs' rows packed in order, yielding
        the row count of each and its segments while its IF (with noise) lies in ``self._iq``."""
        job_rows = self._job_rows(jobs)
        dev = self.device
        b = self._rows
        # Per job: its random streams (diffuse salt and noise seed are drawn as when it renders
        # alone) and, if it has bodies, its topology's points array [rows, vertices] with a mesh
        # per launch row (ids fixed while the points are rewritten and refitted).
        streams, bodies, face_offset = [], [], []
        # Entry 0 of the concatenated body face tables is a placeholder (no job has bodies).
        materials, reflectivity = [np.zeros(1, np.int32)], [np.ones(1, np.float32)]
        total_faces = 1
        for job in jobs:
            rng = np.random.default_rng([int(job.seed), 131])
            streams.append((rng, int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 2**31 - 1))))
            body = job.bodies
            face_offset.append(total_faces)
            if body is None or len(body.faces) == 0:
                bodies.append(None)
                continue
            bodies.append(self._body_trees(body))
            total_faces += len(body.faces)
            materials.append(body.material_ids.astype(np.int32))
            refl = body.reflectivity
            reflectivity.append(
                np.ones(len(body.faces), np.float32)
                if refl is None
                else np.asarray(refl, np.float32)
            )
        max_faces = max([len(j.bodies.faces) for j, d in zip(jobs, bodies, strict=True) if d] + [1])
        scene = Scene()
        scene.rooms = wp.array([m.id for m in self._rooms], dtype=wp.uint64, device=dev)
        scene.room_face_offset = self._room_face_offset
        scene.room_material = self._room_material
        scene.room_area = self._room_area
        scene.field_corners = self._field_corners
        scene.body_material = wp.array(np.concatenate(materials), dtype=wp.int32, device=dev)
        scene.body_reflectivity = wp.array(np.concatenate(reflectivity), dtype=float, device=dev)
        scene.body_area = wp.zeros((b, max_faces), dtype=float, device=dev)
        row_room = wp.zeros(b, dtype=wp.int32, device=dev)
        row_bodies = wp.zeros(b, dtype=wp.uint64, device=dev)
        row_face_offset = wp.zeros(b, dtype=wp.int32, device=dev)
        row_salt = wp.zeros(b, dtype=wp.int32, device=dev)
        row_box = wp.zeros((b, MAX_BODY_BOXES), dtype=wp.vec4, device=dev)
        row_grid = wp.zeros((b, MAX_BODY_BOXES), dtype=wp.vec3i, device=dev)
        row_meshes = wp.zeros(b, dtype=wp.int32, device=dev)
        scene.row_room, scene.bodies, scene.row_meshes = row_room, row_bodies, row_meshes
        scene.body_face_offset = row_face_offset
        cfg = self.config
        # The boxes around the bodies' parts: what flag_rays tests the room's legs against, and
        # what a ray over the bodies must meet to be traced.
        parts_needed = self._reuse or cfg.num_rays > cfg.num_grid_rays
        part_count = wp.zeros(b, dtype=wp.int32, device=dev)
        part_lo = wp.zeros((b, MAX_PART_BOXES), dtype=wp.vec3, device=dev)
        part_hi = wp.zeros((b, MAX_PART_BOXES), dtype=wp.vec3, device=dev)
        if self._reuse:
            keys = {(job.room, s[1]) for job, s in zip(jobs, streams, strict=True)}
            self._static_begin(scene, min(len(keys), b))
            row_cache = wp.zeros(b, dtype=wp.int32, device=dev)

        def prepare(segments: list[_Segment]) -> dict:
            """The host's part of a launch (numpy only): each row's room, salt, face offset and
            body vertices, the boxes of its bodies and of their parts."""
            out = {
                "room": np.zeros(b, np.int32),
                "offset": np.zeros(b, np.int32),
                "salt": np.zeros(b, np.int32),
                "boxes": np.zeros((b, MAX_BODY_BOXES, 4), np.float32),
                "grids": np.zeros((b, MAX_BODY_BOXES, 3), np.int32),
                "parts": np.zeros((b, MAX_PART_BOXES, 2, 3), np.float32),
                "counts": np.zeros(b, np.int32),
                "vertices": {},
            }
            for g in segments:
                job = jobs[g.job]
                out["room"][g.lo : g.hi] = job.room
                out["salt"][g.lo : g.hi] = streams[g.job][1]
                d = bodies[g.job]
                if d is None:
                    continue
                out["offset"][g.lo : g.hi] = face_offset[g.job]
                vertices = self._row_vertices(job.bodies, g.first_row, g.hi - g.lo)
                out["vertices"][g] = vertices
                if cfg.num_rays > cfg.num_grid_rays:
                    out["boxes"][g.lo : g.hi], out["grids"][g.lo : g.hi] = self._body_boxes(
                        vertices, job.room
                    )
                if parts_needed:
                    out["counts"][g.lo : g.hi] = _part_boxes(
                        vertices, d["parts"], out["parts"][g.lo : g.hi]
                    )
            return out

        def room_keys(segments: list[_Segment]) -> list[tuple[int, int]]:
            """The (room, diffuse salt) of each segment's room trace without bodies."""
            return [(jobs[g.job].room, streams[g.job][1]) for g in segments]

        launches = list(_pack_rows(job_rows, b))
        if self._reuse:  # the first launch's room traces run while the host prepares it
            self._static_rows(room_keys(launches[0]))
        ready = prepare(launches[0])
        for index, segments in enumerate(launches):
            count = segments[-1].hi
            room_ids, offsets, salts = ready["room"], ready["offset"], ready["salt"]
            boxes, grids, parts, counts = (ready[k] for k in ("boxes", "grids", "parts", "counts"))
            mesh_ids = np.zeros(b, np.uint64)
            for g in segments:
                job = jobs[g.job]
                d = bodies[g.job]
                if d is None:
                    continue
                # A slot's mesh is built once over a body of the topology (the points it starts
                # with), then refitted to each row it holds (no return depends on the tree).
                meshes = d["meshes"]
                rebuild = BODY_TREES == "rebuild"
                if rebuild:
                    d["points"][g.lo : g.hi].assign(ready["vertices"][g])
                for slot in range(g.lo, g.hi):
                    if slot not in meshes or rebuild:
                        meshes[slot] = build_mesh(d["points"][slot], d["indices"])
                    mesh_ids[slot] = meshes[slot].id
                if not rebuild:
                    d["points"][g.lo : g.hi].assign(ready["vertices"][g])
                    for slot in range(g.lo, g.hi):
                        meshes[slot].refit()
                wp.launch(
                    face_areas,
                    dim=(g.hi - g.lo, len(job.bodies.faces)),
                    inputs=[d["points"][g.lo : g.hi], d["indices"]],
                    outputs=[scene.body_area[g.lo : g.hi]],
                    device=dev,
                )
            row_room.assign(room_ids)
            row_bodies.assign(mesh_ids)
            row_meshes.assign(np.where(mesh_ids != 0, 2, 1).astype(np.int32))
            row_face_offset.assign(offsets)
            row_salt.assign(salts)
            row_box.assign(boxes)
            row_grid.assign(grids)
            part_count.assign(counts)
            part_lo.assign(parts[:, :, 0])
            part_hi.assign(parts[:, :, 1])
            inputs = self._trace_inputs(
                scene, row_box, row_grid, (part_count, part_lo, part_hi), row_salt
            )
            if self._reuse:
                slots = self._static_rows(room_keys(segments))
                cache = np.zeros(b, np.int32)
                for g, slot in zip(segments, slots, strict=True):
                    cache[g.lo : g.hi] = slot
                row_cache.assign(cache)
                self._row_cache = row_cache
                self._trace_changed(
                    inputs,
                    count,
                    row_room,
                    part_count,
                    part_lo,
                    part_hi,
                    (row_box, row_grid, self._body_jitter),
                )
            else:
                self._traced_rays = count * cfg.num_rays
                wp.launch(
                    trace_paths,
                    block_dim=TRACE_BLOCK,
                    dim=count * cfg.num_rays,
                    inputs=[*inputs, self._no_items, 0],
                    outputs=[self._row_slots],
                    device=dev,
                )
            self._traced_rows = count
            self._synthesize(count, segments, streams)
            # The next launch's host work while the device runs this one (the caller's read of
            # this launch's results waits for it).
            if index + 1 < len(launches):
                ready = prepare(launches[index + 1])
            yield count, segments

    def _trace_inputs(self, scene: Scene, row_box, row_grid, row_parts, row_salt) -> list:
        """The inputs of the tracer's kernels up to the rays to trace: the scene, the materials
        and a ``kernels.paths.Tracing`` of the rows' boxes of bodies, grids, parts and diffuse salts."""
        cfg, radar = self.config, self.radar
        t = Tracing()
        t.origins, t.boresights = self._origins, self._boresights
        t.radar_positions, t.radar_rotations = self._radar_positions, self._radar_rotations
        t.gain0 = float(10 ** (radar.antenna_gain_dbi / 10))
        t.exponent = float(radar.pattern_exponent)
        t.directions, t.ray_solid_angle, t.ray_to_centre = self._dirs, self._omega, self._to_centre
        t.cell_azimuth, t.cell_elevation = float(self._cell_rad[0]), float(self._cell_rad[1])
        t.grid_rays = cfg.num_grid_rays
        t.body_box, t.body_grid, t.body_jitter = row_box, row_grid, self._body_jitter
        t.part_count, t.part_lo, t.part_hi = row_parts
        t.band_top = (radar.start_frequency_hz + radar.bandwidth_hz) / radar.center_frequency_hz
        t.specular_scale, t.diffuse_scale = self._specular_scale, self._diffuse_scale
        t.wavenumber = 2 * np.pi / radar.wavelength_m
        t.max_distance = radar.max_range_m * 2
        t.bounces = cfg.bounces
        t.row_salt = row_salt
        return [scene, self._materials, t]

    def _slots(self, point, length, amplitude, queries, legs=None, mask=None) -> PathSlots:
        """A ``kernels.paths.PathSlots`` over these arrays (no legs: not logged)."""
        out = PathSlots()
        out.vertex_point, out.vertex_length, out.vertex_amplitude = point, length, amplitude
        out.queries = queries
        out.leg_end = self._no_legs if legs is None else legs
        out.leg_mask = self._no_mask if mask is None else mask
        return out


_MESH_PARTS: dict = {}  # (vertices, digest of the faces) -> _mesh_parts' result


def _mesh_parts(faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The connected parts of a mesh with ``faces`` [F, 3] over ``num_vertices`` vertices, at
    most MAX_PART_BOXES - 1 (consecutive parts, in the order of their first vertex, share one
    beyond that). Computed once per topology in a process (every sequence of a corpus shares the
    body's; the labelling takes tens of ms).

    Returns:
      (vertices [V'] of the faces, part by part; the index in it where each part starts [P]).
    """
    key = _topology(faces, num_vertices)
    if key not in _MESH_PARTS:
        if len(_MESH_PARTS) >= 16:
            _MESH_PARTS.clear()
        _MESH_PARTS[key] = _label_parts(np.asarray(faces, np.int64), num_vertices)
    return _MESH_PARTS[key]


def _topology(faces: np.ndarray, num_vertices: int) -> tuple:
    """A key of a mesh's topology: its vertex count, faces' shape and their digest."""
    faces = np.ascontiguousarray(faces, np.int64)
    return (num_vertices, faces.shape, hashlib.sha1(faces.tobytes()).hexdigest())


def _label_parts(faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_mesh_parts`, computed."""
    label = np.arange(num_vertices)
    while True:  # every vertex takes its faces' lowest label until none changes
        low = label[faces].min(axis=1)
        nxt = label.copy()
        for k in range(3):
            np.minimum.at(nxt, faces[:, k], low)
        nxt = nxt[nxt]
        if np.array_equal(nxt, label):
            break
        label = nxt
    used = np.unique(faces)
    order = used[np.argsort(label[used], kind="stable")]
    starts = np.flatnonzero(np.r_[True, np.diff(label[order]) != 0])
    per_box = -(-len(starts) // (MAX_PART_BOXES - 1))
    return order, starts[::per_box]


def _part_boxes(vertices: np.ndarray, parts: tuple[np.ndarray, np.ndarray], out: np.ndarray) -> int:
    """Writes the world boxes around the bodies' parts of each row, from its vertices [rows, V, 3]
    [m]: ``out`` [rows, MAX_PART_BOXES, (low, high), 3] gets the box around them all at 0 and
    each part's at 1 to P, each PART_BOX_MARGIN_M wider. Returns the boxes per row, 1 + P."""
    order, starts = parts
    v = vertices[:, order]
    lo = np.minimum.reduceat(v, starts, axis=1) - PART_BOX_MARGIN_M
    hi = np.maximum.reduceat(v, starts, axis=1) + PART_BOX_MARGIN_M
    out[:, 0, 0], out[:, 0, 1] = lo.min(axis=1), hi.max(axis=1)
    out[:, 1 : 1 + len(starts), 0], out[:, 1 : 1 + len(starts), 1] = lo, hi
    return 1 + len(starts)


def _pack_rows(job_rows: list[int], rows_per_launch: int):
    """Yields, launch by launch, the segments that pack the jobs' rows back to back into launches
    of ``rows_per_launch`` rows (the last may be shorter)."""
    segments, count = [], 0
    for job, rows in enumerate(job_rows):
        done = 0
        while done < rows:
            take = min(rows_per_launch - count, rows - done)
            segments.append(_Segment(job, count, count + take, done))
            done += take
            count += take
            if count == rows_per_launch:
                yield segments
                segments, count = [], 0
    if segments:
        yield segments


def if_from_paths(
    radar: RadarConfig,
    pose: RadarPose,
    points_m: np.ndarray,
    lengths_m: np.ndarray,
    amplitudes: np.ndarray,
    device: str = "cpu",
) -> np.ndarray:
    """Noise-free IF samples of given propagation paths (e.g. ideal point targets).

    Args:
      radar: the radar.
      pose: its pose in the world.
      points_m: [frames, paths, 3] last vertex of each path [m], world frame.
      lengths_m: [frames, paths] path length from the transmitter to that vertex [m].
      amplitudes: [frames, paths] complex received amplitude [sqrt(W)].
      device: Warp device.

    Returns:
      [frames, channels, samples] complex64, channels as in :meth:`Renderer.if_samples`; each path
      is a single vertex seen from every channel's transmitter and receiver.
    """
    dev = check_device(device)
    tx, rx = _channels_m(radar)
    origin = np.asarray(radar.tx_position_m, np.float64)
    out = wp.zeros((np.shape(lengths_m)[0], len(rx), radar.num_samples), dtype=wp.vec2, device=dev)
    wp.launch(
        synthesize_if,
        dim=out.shape,
        inputs=[
            wp.array(np.asarray(points_m, np.float32), dtype=wp.vec3, device=dev),
            wp.array(np.asarray(lengths_m, np.float32), dtype=float, device=dev),
            complex_array(amplitudes, dev),
            1,
            wp.vec3(*pose.to_world(origin).astype(np.float32)),
            wp.array(pose.to_world(tx).astype(np.float32), dtype=wp.vec3, device=dev),
            wp.array(pose.to_world(rx).astype(np.float32), dtype=wp.vec3, device=dev),
            radar.start_frequency_hz,
            radar.slope_hz_per_s,
            1.0 / radar.sample_rate_hz,
            wp.zeros((1, 1, 2), dtype=float, device=dev),
            0.0,
        ],
        outputs=[out],
        device=dev,
    )
    return _complex(out.numpy())


def _channels_m(radar: RadarConfig) -> tuple[np.ndarray, np.ndarray]:
    """Transmitter and receiver [channels, 3] [m], radar frame: the horizontal view's channels,
    then the vertical view's."""
    (th, rh), (tv, rv) = radar.channels_m("horizontal"), radar.channels_m("vertical")
    return np.concatenate([th, tv]), np.concatenate([rh, rv])


def _power(field: np.ndarray) -> np.ndarray:
    """float32 |field|^2."""
    return (field.real**2 + field.imag**2).astype(np.float32)


def _complex(iq: np.ndarray) -> np.ndarray:
    """complex64 from Warp's (re, im) pairs [..., 2]."""
    return (iq[..., 0] + 1j * iq[..., 1]).astype(np.complex64)
