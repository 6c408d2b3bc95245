"""The renderer: a static room built once, bodies refitted per frame, heatmap pairs out.

Typical use::

    renderer = Renderer(radar_preset("lowres"), room_mesh, radar_pose, device="cpu")
    maps = renderer.render(bodies, seed=3)   # Heatmaps with [T, depth, azimuth] and [T, depth, elevation]
"""

from __future__ import annotations

import os
import sys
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
from rfworld.rf_render.materials import MaterialTable
from rfworld.rf_render.radar import RadarConfig
from rfworld.rf_render.scene import BodySequence, RadarPose, TriangleMesh
from rfworld.rf_render.tracer import (
    Materials,
    Scene,
    bin_delays,
    face_areas,
    synthesize_if,
    synthesize_if_by_antenna,
    trace_paths,
)

SYNTHESES = ("binned", "exact")
"""IF synthesis: ``exact`` sums every vertex into every IF sample of every channel; ``binned``
histograms each channel's exact delays into M = BIN_OVERSAMPLING x samples bins and gets the IF by an
inverse FFT (phase error at most pi / (2 BIN_OVERSAMPLING) rad at the chirp's ends; far cheaper)."""

BIN_OVERSAMPLING = 32
"""Delay bins per IF sample in binned synthesis."""

VIEWS = ("horizontal", "vertical")

PHASE_NOISE_STEPS = 16
"""Delays at which the residual phase noise is tabulated, over the IF band's longest delay."""


@dataclass(frozen=True)
class RenderConfig:
    """Ray budget and options.

    Attributes:
      rays_azimuth: primary rays across the azimuth field of view.
      rays_elevation: primary rays across the elevation field of view.
      add_noise: add thermal receiver noise (from the radar's noise figure).
      frames_per_launch: frames traced in one launch (each with all its chirps).
      bounces: scattering vertices per path, K (1: direct returns only; each vertex reflects or
        transmits, so K = 2 adds wall-body multipath and what lies behind walls and furniture).
      range_window: taper of the range FFT (``heatmap.WINDOWS``).
      array_window: taper of each view's sum over elements (``heatmap.WINDOWS``).
      synthesis: IF synthesis, one of ``SYNTHESES``.
      doppler: also output range-angle-Doppler power (radars with several chirps per frame).
      doppler_window: taper over the chirps of a frame (``heatmap.WINDOWS``).
      polar: also output heatmaps on polar (range x angle) grids.
      deterministic: make the float atomics of binned synthesis run-to-run deterministic on CUDA
        (Warp's ``DeterministicMode.RUN_TO_RUN`` for the tracer module, for every renderer of the
        process from then on; slower). The CPU backend is single-threaded and always deterministic;
        without this option CUDA results vary in the last bits between runs (the sum order of the
        atomics), and ``synthesis="exact"`` is deterministic on both.
    """

    rays_azimuth: int = 96
    rays_elevation: int = 64
    add_noise: bool = True
    frames_per_launch: int = 16
    bounces: int = 2
    range_window: str = "hann"
    array_window: str = "hann"
    synthesis: str = "binned"
    doppler: bool = False
    doppler_window: str = "hann"
    polar: bool = False
    deterministic: bool = False

    def __post_init__(self):
        for name in ("rays_azimuth", "rays_elevation", "frames_per_launch"):
            if getattr(self, name) < 1:
                raise InputError(f"{name} must be >= 1 (got {getattr(self, name)})")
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
    def num_rays(self) -> int:
        return self.rays_azimuth * self.rays_elevation

    @property
    def slots_per_ray(self) -> int:
        """Recorded vertices per primary ray: K per choice sequence, 2^(K-1) sequences."""
        return self.bounces * 2 ** (self.bounces - 1)

    def to_dict(self) -> dict:
        return {
            "rays_azimuth": self.rays_azimuth,
            "rays_elevation": self.rays_elevation,
            "add_noise": self.add_noise,
            "bounces": self.bounces,
            "range_window": self.range_window,
            "array_window": self.array_window,
            "synthesis": self.synthesis,
            "doppler": self.doppler,
            "doppler_window": self.doppler_window,
            "polar": self.polar,
            "deterministic": self.deterministic,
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


def ray_directions(
    radar: RadarConfig, config: RenderConfig, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Stratified, jittered primary rays over the field of view.

    Returns:
      directions [num_rays, 3] unit vectors in the radar frame, and solid angle [num_rays] [sr] that
      each carries (cos(el) d_az d_el at the jittered position: an unbiased estimate).
    """
    rng = np.random.default_rng([int(seed), 4099])
    na, ne = config.rays_azimuth, config.rays_elevation
    a_max, e_max = radar.fov_azimuth_rad, radar.fov_elevation_rad
    da, de = 2 * a_max / na, 2 * e_max / ne
    ia, ie = np.meshgrid(np.arange(na), np.arange(ne), indexing="ij")
    az = -a_max + (ia + rng.random(ia.shape)) * da
    el = -e_max + (ie + rng.random(ie.shape)) * de
    dirs = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)
    return dirs.reshape(-1, 3), (np.cos(el) * da * de).reshape(-1)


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
    """Renders heatmap pairs of bodies moving in one static room.

    One launch traces ``frames_per_launch`` frames (times their chirps), each row with its own
    refitted body mesh, and synthesises all their IF samples; the host sees one copy in and one
    copy out per launch, never one per frame.

    Args:
      radar: the radar configuration.
      room: static room mesh (world frame) with material ids from ``materials``.
      pose: the radar's pose in the world.
      config: ray budget and options.
      materials: material table the mesh ids refer to.
      device: Warp device, ``"cpu"`` or ``"cuda"`` / ``"cuda:N"``.
      seed: seed of the ray jitter (fixed for the renderer's life, so static clutter is static).

    Raises:
      InputError: the room reaches beyond the radar's maximum range, an unknown device, Doppler
        output from a one-chirp radar, or phase noise with binned synthesis.
    """

    def __init__(
        self,
        radar: RadarConfig,
        room: TriangleMesh,
        pose: RadarPose,
        config: RenderConfig | None = None,
        materials: MaterialTable | None = None,
        device: str = "cpu",
        seed: int = 0,
    ):
        self.radar = radar
        self.config = cfg = config or RenderConfig()
        self.materials = materials or MaterialTable()
        self.pose = pose
        self.device = check_device(device)
        farthest = float(np.linalg.norm(pose.to_radar(room.vertices), axis=1).max())
        if farthest > radar.max_range_m:
            raise InputError(
                f"radar {radar.name}: maximum range {radar.max_range_m:.2f} m is shorter than the "
                f"room, which reaches {farthest:.2f} m from the radar"
            )
        if room.material_ids.max(initial=0) >= len(self.materials.materials):
            raise InputError("room material ids exceed the material table")
        if cfg.doppler and radar.chirps_per_frame < 2:
            raise InputError(
                f"Doppler output needs chirps_per_frame >= 2 (radar {radar.name} has "
                f"{radar.chirps_per_frame})"
            )
        if radar.phase_noise_linewidth_hz > 0 and cfg.synthesis != "exact":
            raise InputError("phase noise needs synthesis 'exact' (binned synthesis has none)")
        dev = self.device
        if cfg.deterministic:
            from rfworld.rf_render import tracer

            wp.set_module_options(
                {
                    "deterministic": wp.DeterministicMode.RUN_TO_RUN,
                    "deterministic_max_records": max(1, radar.num_channels("horizontal") * 2),
                },
                module=tracer,
            )
        self._room = wp.Mesh(
            points=wp.array(room.vertices.astype(np.float32), dtype=wp.vec3, device=dev),
            indices=wp.array(room.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev),
        )
        self._room_material = wp.array(room.material_ids.astype(np.int32), device=dev)
        self._room_area = wp.zeros((1, len(room.faces)), dtype=float, device=dev)
        wp.launch(
            face_areas,
            dim=(1, len(room.faces)),
            inputs=[self._room.points.reshape((1, -1)), self._room.indices],
            outputs=[self._room_area],
            device=dev,
        )
        dirs, omega = ray_directions(radar, cfg, seed)
        self._dirs = wp.array(
            (dirs @ pose.rotation.T).astype(np.float32), dtype=wp.vec3, device=dev
        )
        self._omega = wp.array(omega.astype(np.float32), device=dev)
        self._boresight = wp.vec3(*np.asarray(pose.rotation, np.float64)[:, 1].astype(np.float32))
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
        tx, rx = _channels_m(radar)
        self._origin = wp.vec3(*pose.to_world(np.asarray(radar.tx_position_m)).astype(np.float32))
        self._tx = wp.array(pose.to_world(tx).astype(np.float32), dtype=wp.vec3, device=dev)
        self._rx = wp.array(pose.to_world(rx).astype(np.float32), dtype=wp.vec3, device=dev)
        self._num_channels = len(rx)
        self._chirps = radar.chirps_per_frame
        self._rows = cfg.frames_per_launch * self._chirps
        n = cfg.num_rays * cfg.slots_per_ray
        b = self._rows
        self._hit_point = wp.zeros((b, n), dtype=wp.vec3, device=dev)
        self._hit_length = wp.zeros((b, n), dtype=float, device=dev)
        self._hit_amp = wp.zeros((b, n), dtype=wp.vec2, device=dev)
        self._iq = wp.zeros((b, self._num_channels, radar.num_samples), dtype=wp.vec2, device=dev)
        if cfg.synthesis == "binned":
            self._bins = wp.zeros(
                (b, self._num_channels, BIN_OVERSAMPLING * radar.num_samples),
                dtype=wp.vec2,
                device=dev,
            )
        self._no_phase_noise = wp.zeros((1, 1, 2), dtype=float, device=dev)
        self.beamformer = Beamformer(radar, cfg.range_window, cfg.array_window)
        self.imager = DeviceImager(self.beamformer, b, self._num_channels, dev)
        tables = {("cartesian", v): self.beamformer.tables[v] for v in VIEWS}
        self.polar_grids = None
        if cfg.polar:
            self.polar_grids = (
                polar_grid(radar.grids.horizontal, radar.fov_azimuth_rad),
                polar_grid(radar.grids.vertical, radar.fov_elevation_rad),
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

    def _synthesize(self, first_row: int, count: int, rng: np.random.Generator, noise_seed: int):
        """Leaves the IF [count, channels, samples] of the first ``count`` traced rows, with
        thermal noise when the config adds it, in ``self._iq`` on the device; ``first_row`` is the
        sequence row of the launch's first row (it indexes the noise)."""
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
            self._bins.zero_()
            t_mid = (radar.num_samples - 1) / 2 / radar.sample_rate_hz
            bin_delay = radar.sample_rate_hz / (self._bins.shape[2] * radar.slope_hz_per_s)
            wp.launch(
                bin_delays,
                dim=(count, self._hit_amp.shape[1]),
                inputs=[*paths, *geometry, t_mid, bin_delay],
                outputs=[self._bins],
                device=self.device,
            )
            bins = self._bins
            fft_rows(bins.reshape((bins.shape[0] * bins.shape[1], bins.shape[2])), inverse=True)
            source = bins
        else:
            noise, tau_step = self._phase_noise(rng, count)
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
        wp.launch(
            take_samples,
            dim=(count, self._num_channels, radar.num_samples),
            inputs=[source, first_row, float(sigma), noise_seed],
            outputs=[self._iq],
            device=self.device,
        )

    def render(
        self, bodies: BodySequence | None, num_frames: int | None = None, seed: int = 0
    ) -> Heatmaps:
        """Renders every frame of ``bodies`` (or ``num_frames`` empty-room frames when None).

        Args:
          bodies: the people, world frame, material ids from the renderer's table.
          num_frames: frame count when ``bodies`` is None.
          seed: seed of the receiver noise and of the diffuse phases.
        """
        out = {key: [] for key in ("cartesian", "doppler", "polar")}
        chirps = self._chirps
        taper = window(self.config.doppler_window, chirps)[None, :, None, None]
        for count in self._launches(bodies, num_frames, seed):
            frames = count // chirps
            spectra = self.imager.spectra(self._iq, count)
            for kind in ("cartesian", "polar") if self.config.polar else ("cartesian",):
                maps = {}
                for v in VIEWS:
                    tables, field = self._tables[kind, v], self._fields[kind, v]
                    self.imager.field(spectra, count, tables, field)
                    power = self._powers[kind, v]
                    wp.launch(
                        chirp_mean_power,
                        dim=(frames, tables.num_pixels),
                        inputs=[field, chirps],
                        outputs=[power],
                        device=self.device,
                    )
                    # A copy: on the CPU, .numpy() is a view the next launch overwrites.
                    maps[v] = power.numpy()[:frames].reshape(frames, *tables.shape).copy()
                    if kind == "cartesian" and self.config.doppler:
                        f = _complex(field.numpy()[:count]).reshape(frames, chirps, *tables.shape)
                        spectrum = np.fft.fftshift(np.fft.fft(f * taper, axis=1), axes=1)
                        maps["doppler", v] = _power(spectrum / taper.sum())
                out[kind].append({v: maps[v] for v in VIEWS})
                if ("doppler", "horizontal") in maps:
                    out["doppler"].append({v: maps["doppler", v] for v in VIEWS})

        def joined(key, view):
            return np.concatenate([b[view] for b in out[key]]) if out[key] else None

        return Heatmaps(
            horizontal=joined("cartesian", "horizontal"),
            vertical=joined("cartesian", "vertical"),
            fov_horizontal=self.beamformer.tables["horizontal"].fov.copy(),
            fov_vertical=self.beamformer.tables["vertical"].fov.copy(),
            doppler_horizontal=joined("doppler", "horizontal"),
            doppler_vertical=joined("doppler", "vertical"),
            polar_horizontal=joined("polar", "horizontal"),
            polar_vertical=joined("polar", "vertical"),
            polar_grids=self.polar_grids,
        )

    def if_samples(
        self, bodies: BodySequence | None, num_frames: int | None = None, seed: int = 0
    ) -> np.ndarray:
        """[frames, chirps, channels, samples] complex64 IF samples [sqrt(W)] (the horizontal
        view's channels, then the vertical view's), with noise when the config adds it."""
        return np.concatenate(list(self.if_batches(bodies, num_frames, seed)))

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

    def if_batches(self, bodies: BodySequence | None, num_frames: int | None, seed: int):
        """Yields [frames_per_launch (or fewer), chirps, channels, samples] complex64 IF samples."""
        for count in self._launches(bodies, num_frames, seed):
            iq = _complex(self._iq.numpy()[:count])
            yield iq.reshape(count // self._chirps, self._chirps, *iq.shape[1:])

    def _launches(self, bodies: BodySequence | None, num_frames: int | None, seed: int):
        """Traces and synthesises launch after launch, yielding the row count of each while its
        IF (with noise) lies in ``self._iq`` on the device."""
        if bodies is None:
            if not num_frames or num_frames < 1:
                raise InputError("render needs bodies or a positive num_frames")
            total = int(num_frames)
        else:
            total = bodies.num_frames
        dev = self.device
        b = self._rows
        row_bodies = np.zeros(b, np.uint64)
        meshes = []
        body_material = wp.zeros(1, dtype=wp.int32, device=dev)
        body_reflectivity = wp.ones(1, dtype=float, device=dev)
        body_area = wp.zeros((b, 1), dtype=float, device=dev)
        has_body = bodies is not None and len(bodies.faces) > 0
        if has_body:
            num_faces = len(bodies.faces)
            body_points = wp.zeros((b, bodies.vertices.shape[1]), dtype=wp.vec3, device=dev)
            body_points.assign(self._row_vertices(bodies, 0, 1).repeat(b, axis=0))
            indices = wp.array(
                bodies.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev
            )
            # One mesh per row over that row's slice of ``body_points``: ids stay fixed while
            # the points are rewritten and refitted.
            meshes = [wp.Mesh(points=body_points[k], indices=indices) for k in range(b)]
            row_bodies[:] = [m.id for m in meshes]
            body_material = wp.array(bodies.material_ids.astype(np.int32), device=dev)
            refl = bodies.reflectivity
            if refl is None:
                refl = np.ones(num_faces, np.float32)
            body_reflectivity = wp.array(np.asarray(refl, np.float32), device=dev)
            body_area = wp.zeros((b, num_faces), dtype=float, device=dev)
        rng = np.random.default_rng([int(seed), 131])
        salt = int(rng.integers(0, 2**31 - 1))
        noise_seed = int(rng.integers(0, 2**31 - 1))
        scene = Scene()
        scene.room = self._room.id
        scene.room_material = self._room_material
        scene.room_area = self._room_area.reshape((-1,))
        scene.bodies = wp.array(row_bodies, dtype=wp.uint64, device=dev)
        scene.body_material = body_material
        scene.body_reflectivity = body_reflectivity
        scene.body_area = body_area
        cfg = self.config
        chirps = self._chirps
        for start in range(0, total * chirps, b):
            count = min(b, total * chirps - start)
            if has_body:
                rows = self._row_vertices(bodies, start, count)
                if count < b:
                    rows = np.concatenate([rows, rows[-1:].repeat(b - count, axis=0)])
                body_points.assign(rows)
                for mesh in meshes[:count]:
                    mesh.refit()
                wp.launch(
                    face_areas,
                    dim=(count, num_faces),
                    inputs=[body_points, indices],
                    outputs=[body_area],
                    device=dev,
                )
            wp.launch(
                trace_paths,
                dim=(count, cfg.num_rays),
                inputs=[
                    scene,
                    self._materials,
                    self._origin,
                    self._boresight,
                    float(10 ** (self.radar.antenna_gain_dbi / 10)),
                    float(self.radar.pattern_exponent),
                    self._dirs,
                    self._omega,
                    self._specular_scale,
                    self._diffuse_scale,
                    2 * np.pi / self.radar.wavelength_m,
                    self.radar.max_range_m * 2,
                    cfg.bounces,
                    salt,
                ],
                outputs=[self._hit_point, self._hit_length, self._hit_amp],
                device=dev,
            )
            self._synthesize(start, count, rng, noise_seed)
            yield count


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
