"""What a render is asked for and what it gives: the ray budget and options (``RenderConfig``),
a sequence to render (``RenderJob``) and the heatmaps out (``Heatmaps``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.rf_render.grid import PolarGrid
from rfworld.rf_render.heatmap import WINDOWS
from rfworld.rf_render.kernels.geometry import BVH_CONSTRUCTORS
from rfworld.rf_render.scene import BodySequence

SYNTHESES = ("binned", "exact")
"""IF synthesis: ``exact`` sums every vertex into every IF sample of every channel; ``binned``
histograms each channel's exact delays into M = BIN_OVERSAMPLING x samples bins and gets the IF by an
inverse FFT (phase error at most pi / (2 BIN_OVERSAMPLING) rad at the chirp's ends; far cheaper)."""


TRACE_STEPS = ("auto", "ray", "wavefront")
"""``RenderConfig.trace_steps``: how the rays a launch traces again are traced."""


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
      trace_steps: how a launch that reuses the static room traces the rays its bodies may change:
        "ray" (a thread per ray follows its choice sequences one after another,
        ``kernels.paths.trace_paths``), "wavefront" (a thread per ray to its first vertex, then a
        thread per sequence to follow, ``kernels.paths.trace_first`` and ``trace_sequences``) or
        "auto": the wavefront on CUDA (it fills warps that a thread per ray leaves mostly idle), a
        thread per ray on the CPU (one thread, where the wavefront's extra passes cost more). The
        same heatmaps bit for bit; a speed setting.
      bvh_constructor: the BVH every room and body mesh is built with (``BVH_CONSTRUCTORS``: "sah"
        on every device by default; "warp" is Warp's choice per device). No return depends on the
        tree; a speed setting.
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
    trace_steps: str = "auto"
    bvh_constructor: str = "sah"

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
        for name, value, allowed in (
            ("trace_steps", self.trace_steps, TRACE_STEPS),
            ("bvh_constructor", self.bvh_constructor, BVH_CONSTRUCTORS),
        ):
            if value not in allowed:
                raise InputError(f"unknown {name} {value!r}; choose one of: {', '.join(allowed)}")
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
