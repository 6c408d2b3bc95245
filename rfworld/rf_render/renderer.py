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
from rfworld.rf_render.heatmap import Beamformer
from rfworld.rf_render.materials import MaterialTable
from rfworld.rf_render.radar import RadarConfig
from rfworld.rf_render.scene import BodySequence, RadarPose, TriangleMesh
from rfworld.rf_render.tracer import (
    Materials,
    Scene,
    face_areas,
    synthesize_if,
    synthesize_if_by_antenna,
    trace_paths,
)


@dataclass(frozen=True)
class RenderConfig:
    """Ray budget and options.

    Attributes:
      rays_azimuth: primary rays across the azimuth field of view.
      rays_elevation: primary rays across the elevation field of view.
      add_noise: add thermal receiver noise (from the radar's noise figure).
      frames_per_launch: frames traced before one IF-synthesis launch.
      bounces: scattering vertices per path, K (1: direct returns only; each vertex reflects or
        transmits, so K = 2 adds wall-body multipath and what lies behind walls and furniture).
      range_window: taper of the range FFT (``heatmap.WINDOWS``).
      array_window: taper of each view's sum over elements (``heatmap.WINDOWS``).
    """

    rays_azimuth: int = 96
    rays_elevation: int = 64
    add_noise: bool = True
    frames_per_launch: int = 16
    bounces: int = 2
    range_window: str = "hann"
    array_window: str = "hann"

    def __post_init__(self):
        for name in ("rays_azimuth", "rays_elevation", "frames_per_launch"):
            if getattr(self, name) < 1:
                raise InputError(f"{name} must be >= 1 (got {getattr(self, name)})")
        if not 1 <= self.bounces <= 4:
            raise InputError(f"bounces must be 1 to 4 (got {self.bounces})")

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
        }


@dataclass(frozen=True)
class Heatmaps:
    """Rendered heatmap pairs.

    Attributes:
      horizontal: [num_frames, depth, azimuth] float32 power [W] per pixel.
      vertical: [num_frames, depth, elevation] float32 power [W] per pixel.
      fov_horizontal: [depth, azimuth] bool, True inside the field of view (power is 0 outside).
      fov_vertical: [depth, elevation] bool.
    """

    horizontal: np.ndarray
    vertical: np.ndarray
    fov_horizontal: np.ndarray
    fov_vertical: np.ndarray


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

    Args:
      radar: the radar configuration.
      room: static room mesh (world frame) with material ids from ``materials``.
      pose: the radar's pose in the world.
      config: ray budget and options.
      materials: material table the mesh ids refer to.
      device: Warp device, ``"cpu"`` or ``"cuda"`` / ``"cuda:N"``.
      seed: seed of the ray jitter (fixed for the renderer's life, so static clutter is static).

    Raises:
      InputError: the room reaches beyond the radar's maximum range, or an unknown device.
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
        self.config = config or RenderConfig()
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
        dev = self.device
        self._room = wp.Mesh(
            points=wp.array(room.vertices.astype(np.float32), dtype=wp.vec3, device=dev),
            indices=wp.array(room.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev),
        )
        self._room_material = wp.array(room.material_ids.astype(np.int32), device=dev)
        self._room_area = wp.zeros(len(room.faces), dtype=float, device=dev)
        wp.launch(
            face_areas,
            dim=len(room.faces),
            inputs=[self._room.points, self._room.indices],
            outputs=[self._room_area],
            device=dev,
        )
        dirs, omega = ray_directions(radar, self.config, seed)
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
        rx_radar = _receivers_m(radar)
        self._tx = wp.vec3(*pose.to_world(np.asarray(radar.tx_position_m)).astype(np.float32))
        self._rx = wp.array(pose.to_world(rx_radar).astype(np.float32), dtype=wp.vec3, device=dev)
        self._num_antennas = len(rx_radar)
        b = self.config.frames_per_launch
        n = self.config.num_rays * self.config.slots_per_ray
        self._hit_point = wp.zeros((b, n), dtype=wp.vec3, device=dev)
        self._hit_length = wp.zeros((b, n), dtype=float, device=dev)
        self._hit_amp = wp.zeros((b, n), dtype=wp.vec2, device=dev)
        self._iq = wp.zeros((b, self._num_antennas, radar.num_samples), dtype=wp.vec2, device=dev)
        self.beamformer = Beamformer(radar, self.config.range_window, self.config.array_window)
        lam = radar.wavelength_m
        self._specular_scale = float(np.sqrt(radar.tx_power_w) / (4 * np.pi))
        self._diffuse_scale = float(np.sqrt(radar.tx_power_w * lam**2 / (4 * np.pi) ** 3))

    def _synthesize(self, count: int) -> None:
        """IF samples of the first ``count`` traced frames into ``self._iq``."""
        radar = self.radar
        common = [
            self._rx,
            radar.start_frequency_hz,
            radar.slope_hz_per_s,
            1.0 / radar.sample_rate_hz,
        ]
        if self.device.is_cpu:
            self._iq.zero_()
            wp.launch(
                synthesize_if_by_antenna,
                dim=(count, self._num_antennas),
                inputs=[
                    self._hit_point,
                    self._hit_length,
                    self._hit_amp,
                    self._hit_amp.shape[1],
                    radar.num_samples,
                    *common,
                ],
                outputs=[self._iq],
                device=self.device,
            )
        else:
            wp.launch(
                synthesize_if,
                dim=(count, self._num_antennas, radar.num_samples),
                inputs=[
                    self._hit_point,
                    self._hit_length,
                    self._hit_amp,
                    self._hit_amp.shape[1],
                    *common,
                ],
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
        out_h, out_v = [], []
        for iq in self.if_batches(bodies, num_frames, seed):
            spectrum = self.beamformer.range_spectrum(iq)
            out_h.append(self.beamformer.view(spectrum, "horizontal"))
            out_v.append(self.beamformer.view(spectrum, "vertical"))
        return Heatmaps(
            horizontal=np.concatenate(out_h),
            vertical=np.concatenate(out_v),
            fov_horizontal=self.beamformer.tables["horizontal"].fov.copy(),
            fov_vertical=self.beamformer.tables["vertical"].fov.copy(),
        )

    def if_samples(
        self, bodies: BodySequence | None, num_frames: int | None = None, seed: int = 0
    ) -> np.ndarray:
        """[frames, antennas, samples] complex64 IF samples [sqrt(W)] (horizontal array's
        elements, then the vertical array's), with noise when the config adds it."""
        return np.concatenate(list(self.if_batches(bodies, num_frames, seed)))

    def if_batches(self, bodies: BodySequence | None, num_frames: int | None, seed: int):
        """Yields [frames_per_launch (or fewer), antennas, samples] complex64 IF samples."""
        if bodies is None:
            if not num_frames or num_frames < 1:
                raise InputError("render needs bodies or a positive num_frames")
            total = int(num_frames)
        else:
            total = bodies.num_frames
        dev = self.device
        body_mesh = None
        body_material = wp.zeros(1, dtype=wp.int32, device=dev)
        body_reflectivity = wp.ones(1, dtype=float, device=dev)
        body_area = wp.zeros(1, dtype=float, device=dev)
        if bodies is not None and len(bodies.faces):
            body_mesh = wp.Mesh(
                points=wp.array(bodies.vertices[0].astype(np.float32), dtype=wp.vec3, device=dev),
                indices=wp.array(
                    bodies.faces.astype(np.int32).reshape(-1), dtype=wp.int32, device=dev
                ),
            )
            body_material = wp.array(bodies.material_ids.astype(np.int32), device=dev)
            refl = bodies.reflectivity
            if refl is None:
                refl = np.ones(len(bodies.faces), np.float32)
            body_reflectivity = wp.array(np.asarray(refl, np.float32), device=dev)
            body_area = wp.zeros(len(bodies.faces), dtype=float, device=dev)
        rng = np.random.default_rng([int(seed), 131])
        salt = int(rng.integers(0, 2**31 - 1))
        # The body mesh keeps its id while its points are refitted: one scene serves every frame.
        scene = Scene()
        scene.room = self._room.id
        scene.room_material = self._room_material
        scene.room_area = self._room_area
        scene.body = wp.uint64(0) if body_mesh is None else body_mesh.id
        scene.body_material = body_material
        scene.body_reflectivity = body_reflectivity
        scene.body_area = body_area
        b = self.config.frames_per_launch
        for start in range(0, total, b):
            count = min(b, total - start)
            for k in range(count):
                if body_mesh is not None:
                    body_mesh.points.assign(bodies.vertices[start + k].astype(np.float32))
                    body_mesh.refit()
                    wp.launch(
                        face_areas,
                        dim=len(bodies.faces),
                        inputs=[body_mesh.points, body_mesh.indices],
                        outputs=[body_area],
                        device=dev,
                    )
                wp.launch(
                    trace_paths,
                    dim=(self.config.num_rays, 2 ** (self.config.bounces - 1)),
                    inputs=[
                        scene,
                        self._materials,
                        self._tx,
                        self._boresight,
                        float(10 ** (self.radar.antenna_gain_dbi / 10)),
                        float(self.radar.pattern_exponent),
                        self._dirs,
                        self._omega,
                        self._specular_scale,
                        self._diffuse_scale,
                        2 * np.pi / self.radar.wavelength_m,
                        self.radar.max_range_m * 2,
                        self.config.bounces,
                        k,
                        salt,
                    ],
                    outputs=[self._hit_point, self._hit_length, self._hit_amp],
                    device=dev,
                )
            self._synthesize(count)
            iq = _complex(self._iq.numpy()[:count])
            if self.config.add_noise:
                sigma = np.sqrt(self.radar.noise_power_w / 2)
                iq = iq + (
                    sigma * (rng.standard_normal(iq.shape) + 1j * rng.standard_normal(iq.shape))
                ).astype(np.complex64)
            yield iq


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
      [frames, antennas, samples] complex64, antennas as in :meth:`Renderer.if_samples`.
    """
    dev = check_device(device)
    frames, paths = np.shape(lengths_m)
    rx = _receivers_m(radar)
    amp = np.stack([np.real(amplitudes), np.imag(amplitudes)], axis=-1).astype(np.float32)
    out = wp.zeros((frames, len(rx), radar.num_samples), dtype=wp.vec2, device=dev)
    wp.launch(
        synthesize_if,
        dim=out.shape,
        inputs=[
            wp.array(np.asarray(points_m, np.float32), dtype=wp.vec3, device=dev),
            wp.array(np.asarray(lengths_m, np.float32), dtype=float, device=dev),
            wp.array(amp, dtype=wp.vec2, device=dev),
            paths,
            wp.array(pose.to_world(rx).astype(np.float32), dtype=wp.vec3, device=dev),
            radar.start_frequency_hz,
            radar.slope_hz_per_s,
            1.0 / radar.sample_rate_hz,
        ],
        outputs=[out],
        device=dev,
    )
    return _complex(out.numpy())


def _receivers_m(radar: RadarConfig) -> np.ndarray:
    """[antennas, 3] receive elements [m], radar frame: the horizontal array's, then the vertical's."""
    return np.concatenate([radar.array_m("horizontal"), radar.array_m("vertical")])


def _complex(iq: np.ndarray) -> np.ndarray:
    """complex64 from Warp's (re, im) pairs [..., 2]."""
    return (iq[..., 0] + 1j * iq[..., 1]).astype(np.complex64)
