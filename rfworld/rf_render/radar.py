"""The FMCW radar: waveform, antennas, field of view, output grids, and named presets.

Conventions: two arrays, a horizontal one along the radar's x axis and a vertical one along its z
axis (the T-shaped layout of the RF-Pose line, or two perpendicular MIMO boards as in HIBER and MMVR).
Each view is a list of channels, one per (transmitter, receiver) pair: a single transmitter with a
receive array, or a MIMO virtual array of every TX x RX pair (transmitters fire in turn; the motion
between their chirps is ignored). Positions are in the radar frame [m] (x right, y boresight, z up);
rays are launched from ``tx_position_m`` (the phase centre) and every channel's delay is exact. The IF
of a path of delay tau [s] is ``exp(j 2 pi (f0 tau + S tau t - S tau^2 / 2))`` with slope S = B / Tc
[Hz/s] (complex sampling).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.rf_render.grid import HeatmapGrids, make_grids

SPEED_OF_LIGHT_MPS = 299_792_458.0
"""c [m/s]."""

BOLTZMANN_J_PER_K = 1.380649e-23
"""k_B [J/K]."""

NOISE_TEMPERATURE_K = 290.0
"""Reference temperature T0 [K] of the noise figure."""


@dataclass(frozen=True)
class RadarConfig:
    """A radar and its heatmap grids.

    Attributes:
      name: preset name.
      start_frequency_hz: f0 [Hz].
      bandwidth_hz: swept bandwidth B [Hz].
      chirp_duration_s: ramp time Tc [s].
      num_samples: ADC samples per chirp (complex).
      sample_rate_hz: complex ADC rate fs [Hz].
      chirps_per_frame: chirps per frame (1: no Doppler).
      frame_rate_hz: frames per second [1/s].
      tx_power_w: transmit power Pt [W].
      antenna_gain_dbi: boresight gain of each antenna [dBi].
      pattern_exponent: power pattern G(theta) = G0 cos(theta)^q off boresight [1].
      noise_figure_db: receiver noise figure [dB].
      tx_position_m: (3,) transmitter (single-TX views) and phase centre the rays leave from [m].
      horizontal_rx_m: [num_h, 3] horizontal array receive element positions [m], radar frame.
      vertical_rx_m: [num_v, 3] vertical array receive element positions [m], radar frame.
      fov_azimuth_rad: half-width of the field of view in azimuth [rad].
      fov_elevation_rad: half-width of the field of view in elevation [rad].
      grids: the heatmap grids.
      approximate: True where parameters are reconstructed from papers, not published.
      horizontal_tx_m: [num_tx, 3] transmitters of the horizontal view's MIMO array [m]; empty: the
        single ``tx_position_m``.
      vertical_tx_m: [num_tx, 3] transmitters of the vertical view's MIMO array [m].
      chirp_interval_s: time between chirp starts [s] (0: back to back, ``chirp_duration_s``).
      phase_noise_linewidth_hz: 3 dB linewidth of the oscillator's Wiener phase noise [Hz] (0: none);
        its single-sideband density far from the carrier is linewidth / (pi f^2) [1/Hz], and a path of
        delay tau sees the residual phi(t) - phi(t - tau), of variance 2 pi linewidth tau [rad^2].
    """

    name: str
    start_frequency_hz: float
    bandwidth_hz: float
    chirp_duration_s: float
    num_samples: int
    sample_rate_hz: float
    chirps_per_frame: int
    frame_rate_hz: float
    tx_power_w: float
    antenna_gain_dbi: float
    pattern_exponent: float
    noise_figure_db: float
    tx_position_m: tuple[float, float, float]
    horizontal_rx_m: tuple[tuple[float, float, float], ...]
    vertical_rx_m: tuple[tuple[float, float, float], ...]
    fov_azimuth_rad: float
    fov_elevation_rad: float
    grids: HeatmapGrids
    approximate: bool = False
    horizontal_tx_m: tuple[tuple[float, float, float], ...] = ()
    vertical_tx_m: tuple[tuple[float, float, float], ...] = ()
    chirp_interval_s: float = 0.0
    phase_noise_linewidth_hz: float = 0.0

    @property
    def slope_hz_per_s(self) -> float:
        """Chirp slope S = B / Tc [Hz/s]."""
        return self.bandwidth_hz / self.chirp_duration_s

    @property
    def center_frequency_hz(self) -> float:
        """f0 + B / 2 [Hz]."""
        return self.start_frequency_hz + self.bandwidth_hz / 2

    @property
    def wavelength_m(self) -> float:
        """Wavelength at the centre frequency [m]."""
        return SPEED_OF_LIGHT_MPS / self.center_frequency_hz

    @property
    def sampled_bandwidth_hz(self) -> float:
        """Bandwidth swept while the ADC samples, S * N / fs [Hz]."""
        return self.slope_hz_per_s * self.num_samples / self.sample_rate_hz

    @property
    def range_resolution_m(self) -> float:
        """c / (2 B_sampled) [m]."""
        return SPEED_OF_LIGHT_MPS / (2 * self.sampled_bandwidth_hz)

    @property
    def max_range_m(self) -> float:
        """Unambiguous range with complex sampling, fs c / (2 S) [m]."""
        return self.sample_rate_hz * SPEED_OF_LIGHT_MPS / (2 * self.slope_hz_per_s)

    @property
    def noise_power_w(self) -> float:
        """Thermal noise power per complex IF sample, k T0 F fs [W]."""
        f = 10 ** (self.noise_figure_db / 10)
        return BOLTZMANN_J_PER_K * NOISE_TEMPERATURE_K * f * self.sample_rate_hz

    @property
    def chirp_period_s(self) -> float:
        """Time between chirp starts [s]."""
        return self.chirp_interval_s or self.chirp_duration_s

    @property
    def velocity_resolution_mps(self) -> float:
        """Doppler bin width lambda / (2 chirps T_chirp) [m/s] (radial velocity)."""
        return self.wavelength_m / (2 * self.chirps_per_frame * self.chirp_period_s)

    @property
    def max_velocity_mps(self) -> float:
        """Unambiguous radial velocity +-lambda / (4 T_chirp) [m/s]."""
        return self.wavelength_m / (4 * self.chirp_period_s)

    def channels_m(self, view: str) -> tuple[np.ndarray, np.ndarray]:
        """``view``'s channels: transmitter and receiver positions, each [num_channels, 3] [m],
        transmitter-major (all receivers of the first transmitter, then of the second...)."""
        rx = np.asarray(
            self.horizontal_rx_m if view == "horizontal" else self.vertical_rx_m, np.float64
        ).reshape(-1, 3)
        tx = self.horizontal_tx_m if view == "horizontal" else self.vertical_tx_m
        tx = np.asarray(tx or (self.tx_position_m,), np.float64).reshape(-1, 3)
        return np.repeat(tx, len(rx), axis=0), np.tile(rx, (len(tx), 1))

    def num_channels(self, view: str) -> int:
        return len(self.channels_m(view)[0])

    def virtual_m(self, view: str) -> np.ndarray:
        """[num_channels, 3] virtual element positions tx + rx - phase centre [m]; a single-TX
        view's are its receive elements."""
        tx, rx = self.channels_m(view)
        return tx + rx - np.asarray(self.tx_position_m, np.float64)

    def angular_resolution_rad(self, view: str) -> float:
        """Rayleigh resolution at boresight, wavelength / (virtual) aperture [rad]."""
        axis = 0 if view == "horizontal" else 2
        pos = np.unique(np.round(self.virtual_m(view)[:, axis], 9))
        n = len(pos)
        aperture = (pos.max() - pos.min()) * n / (n - 1)
        return self.wavelength_m / aperture

    def replace(self, **changes) -> RadarConfig:
        """A validated copy with ``changes`` applied."""
        return validate_radar(dataclasses.replace(self, **changes))

    def to_dict(self) -> dict:
        """Every parameter, units in the key names, plus derived figures."""
        return {
            "name": self.name,
            "approximate": self.approximate,
            "start_frequency_hz": self.start_frequency_hz,
            "bandwidth_hz": self.bandwidth_hz,
            "chirp_duration_s": self.chirp_duration_s,
            "num_samples": self.num_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "chirps_per_frame": self.chirps_per_frame,
            "frame_rate_hz": self.frame_rate_hz,
            "tx_power_w": self.tx_power_w,
            "antenna_gain_dbi": self.antenna_gain_dbi,
            "pattern_exponent": self.pattern_exponent,
            "noise_figure_db": self.noise_figure_db,
            "tx_position_m": list(self.tx_position_m),
            "horizontal_rx_m": [list(p) for p in self.horizontal_rx_m],
            "vertical_rx_m": [list(p) for p in self.vertical_rx_m],
            "fov_azimuth_rad": self.fov_azimuth_rad,
            "fov_elevation_rad": self.fov_elevation_rad,
            "horizontal_tx_m": [list(p) for p in self.horizontal_tx_m],
            "vertical_tx_m": [list(p) for p in self.vertical_tx_m],
            "chirp_interval_s": self.chirp_period_s,
            "phase_noise_linewidth_hz": self.phase_noise_linewidth_hz,
            "derived": {
                "slope_hz_per_s": self.slope_hz_per_s,
                "wavelength_m": self.wavelength_m,
                "range_resolution_m": self.range_resolution_m,
                "max_range_m": self.max_range_m,
                "noise_power_w": self.noise_power_w,
                "angular_resolution_horizontal_rad": self.angular_resolution_rad("horizontal"),
                "angular_resolution_vertical_rad": self.angular_resolution_rad("vertical"),
                "channels_horizontal": self.num_channels("horizontal"),
                "channels_vertical": self.num_channels("vertical"),
                "velocity_resolution_mps": self.velocity_resolution_mps,
                "max_velocity_mps": self.max_velocity_mps,
            },
        }


def _ula(num: int, spacing_m: float, axis: int) -> tuple[tuple[float, float, float], ...]:
    offsets = (np.arange(num) - (num - 1) / 2) * spacing_m
    out = []
    for o in offsets:
        p = [0.0, 0.0, 0.0]
        p[axis] = float(o)
        out.append(tuple(p))
    return tuple(out)


def validate_radar(cfg: RadarConfig) -> RadarConfig:
    """Checks a configuration; returns it unchanged.

    Raises:
      InputError: samples that do not fit the chirp, range aliasing over the grid, spatial aliasing
        (element spacing over lambda_min / (1 + sin(fov))), or grids outside the field of view.
    """
    positive = (
        "start_frequency_hz",
        "bandwidth_hz",
        "chirp_duration_s",
        "sample_rate_hz",
        "frame_rate_hz",
        "tx_power_w",
    )
    for name in positive:
        if not getattr(cfg, name) > 0:
            raise InputError(f"radar {cfg.name}: {name} must be > 0 (got {getattr(cfg, name)})")
    if cfg.chirps_per_frame < 1:
        raise InputError(
            f"radar {cfg.name}: chirps_per_frame must be >= 1 (got {cfg.chirps_per_frame})"
        )
    if cfg.chirp_interval_s and cfg.chirp_interval_s < cfg.chirp_duration_s:
        raise InputError(
            f"radar {cfg.name}: chirp_interval_s {cfg.chirp_interval_s} s is shorter than the "
            f"{cfg.chirp_duration_s} s chirp"
        )
    if cfg.chirps_per_frame * cfg.chirp_period_s > 1 / cfg.frame_rate_hz:
        raise InputError(
            f"radar {cfg.name}: {cfg.chirps_per_frame} chirps of {cfg.chirp_period_s} s do not fit "
            f"in a frame at {cfg.frame_rate_hz} frames/s"
        )
    if cfg.phase_noise_linewidth_hz < 0:
        raise InputError(f"radar {cfg.name}: phase_noise_linewidth_hz must be >= 0")
    if cfg.num_samples < 8:
        raise InputError(f"radar {cfg.name}: num_samples must be >= 8 (got {cfg.num_samples})")
    if cfg.num_samples / cfg.sample_rate_hz > cfg.chirp_duration_s * (1 + 1e-9):
        raise InputError(
            f"radar {cfg.name}: {cfg.num_samples} samples at {cfg.sample_rate_hz} Hz last longer than "
            f"the {cfg.chirp_duration_s} s chirp"
        )
    farthest = max(
        float(np.hypot(g.depth.stop_m, max(abs(g.cross.start_m), abs(g.cross.stop_m))))
        for g in (cfg.grids.horizontal, cfg.grids.vertical)
    )
    if farthest > cfg.max_range_m:
        raise InputError(
            f"radar {cfg.name}: maximum range {cfg.max_range_m:.2f} m is shorter than the grid's "
            f"farthest corner at {farthest:.2f} m (raise sample_rate_hz or lower the slope)"
        )
    lam_min = SPEED_OF_LIGHT_MPS / (cfg.start_frequency_hz + cfg.bandwidth_hz)
    for view, fov, axis in (
        ("horizontal", cfg.fov_azimuth_rad, 0),
        ("vertical", cfg.fov_elevation_rad, 2),
    ):
        pos = np.unique(np.round(cfg.virtual_m(view)[:, axis], 9))
        if len(pos) < 2:
            raise InputError(f"radar {cfg.name}: the {view} array needs >= 2 elements")
        spacing = float(np.max(np.diff(pos)))
        limit = lam_min / (1 + np.sin(fov))
        if spacing > limit * (1 + 1e-6):
            raise InputError(
                f"radar {cfg.name}: {view} (virtual) element spacing {spacing * 100:.2f} cm aliases inside the "
                f"+-{np.degrees(fov):.0f} deg field of view (at most {limit * 100:.2f} cm)"
            )
        if not 0 < fov < np.pi / 2:
            raise InputError(f"radar {cfg.name}: {view} field of view must be in (0, 90) deg")
    for grid, fov in (
        (cfg.grids.horizontal, cfg.fov_azimuth_rad),
        (cfg.grids.vertical, cfg.fov_elevation_rad),
    ):
        if grid.depth.start_m < 0:
            raise InputError(f"radar {cfg.name}: {grid.view} grid depth must start at >= 0 m")
        reach = grid.depth.stop_m * np.tan(fov)
        if grid.cross.stop_m <= -reach or grid.cross.start_m >= reach:
            raise InputError(
                f"radar {cfg.name}: the {grid.view} grid [{grid.cross.start_m}, {grid.cross.stop_m}] m "
                f"lies outside the +-{np.degrees(fov):.0f} deg field of view"
            )
    return cfg


def _t_array_radar(
    name: str,
    bandwidth_hz: float,
    chirp_duration_s: float,
    num_samples: int,
    elements: int,
    grid_shapes: tuple[tuple[int, int], tuple[int, int]],
    approximate: bool,
) -> RadarConfig:
    """A 5.4 GHz-start radar with one transmitter and two ``elements``-long arrays in a T, spaced to
    avoid grating lobes over +-60 deg at the top of the band; 30 frames/s, 1 mW, 10 dBi, NF 10 dB."""
    fov = float(np.radians(60))
    lam_min = SPEED_OF_LIGHT_MPS / (5.4e9 + bandwidth_hz)
    spacing = lam_min / (1 + np.sin(fov)) * 0.999
    return RadarConfig(
        name=name,
        start_frequency_hz=5.4e9,
        bandwidth_hz=bandwidth_hz,
        chirp_duration_s=chirp_duration_s,
        num_samples=num_samples,
        sample_rate_hz=num_samples / chirp_duration_s,
        chirps_per_frame=1,
        frame_rate_hz=30.0,
        tx_power_w=1e-3,
        antenna_gain_dbi=10.0,
        pattern_exponent=1.0,
        noise_figure_db=10.0,
        tx_position_m=(0.0, 0.0, 0.0),
        horizontal_rx_m=_ula(elements, spacing, 0),
        vertical_rx_m=_ula(elements, spacing, 2),
        fov_azimuth_rad=fov,
        fov_elevation_rad=fov,
        grids=make_grids((0.0, 8.0), (-4.0, 4.0), (-1.6, 2.0), *grid_shapes),
        approximate=approximate,
    )


def _rfpose() -> RadarConfig:
    # RF-Pose line: 5.4-7.2 GHz sweep and ~12-element arrays from the papers; chirp timing and
    # sampling are not published and chosen here.
    return _t_array_radar("rfpose", 1.8e9, 1.0e-3, 128, 12, ((96, 96), (96, 48)), True)


def _hires() -> RadarConfig:
    # An upper bound for learnability studies, not a product: the RF-Pose band's start with 4 GHz
    # swept (3.7 cm range bins) and 48 + 48 elements (about 4x rfpose's angular resolution), on
    # 5 cm x 6.25 cm grids. What a model learns here and not on rfpose, the radar cannot show.
    return _t_array_radar("hires", 4.0e9, 1.0e-3, 256, 48, ((160, 128), (160, 64)), True)


def _lowres() -> RadarConfig:
    # Cheap and coarse for tests: 1 GHz (15 cm range bins), 8 + 8 elements (~14.5 deg).
    return _t_array_radar("lowres", 1.0e9, 100e-6, 64, 8, ((48, 48), (48, 24)), False)


def _ti77() -> RadarConfig:
    # HIBER-like chirp (77 GHz start, 38.5 MHz/us over a 40 us ramp, 256 complex samples at 8 Msps:
    # 1.23 GHz sampled, 12.2 cm bins, 31 m unambiguous range, 20 frames/s). The arrays are simplified
    # to two perpendicular 3 TX x 4 RX boards (TI IWR1843-class) whose virtual arrays are 12-element
    # half-wavelength ULAs, one along x and one along z, both centred on the phase centre; the
    # grids are HIBER's 5 cm Cartesian planes (8 x 10 m horizontal, 8 x 4 m vertical).
    fov = float(np.radians(60))
    start, slope, ramp = 77e9, 38.5e12, 40e-6
    lam_min = SPEED_OF_LIGHT_MPS / (start + slope * ramp)
    spacing = lam_min / (1 + np.sin(fov)) * 0.999
    return RadarConfig(
        name="ti77",
        start_frequency_hz=start,
        bandwidth_hz=slope * ramp,
        chirp_duration_s=ramp,
        num_samples=256,
        sample_rate_hz=8e6,
        chirps_per_frame=1,
        frame_rate_hz=20.0,
        tx_power_w=10 ** (12 / 10) * 1e-3,
        antenna_gain_dbi=10.0,
        pattern_exponent=1.0,
        noise_figure_db=14.0,
        tx_position_m=(0.0, 0.0, 0.0),
        horizontal_rx_m=_ula(4, spacing, 0),
        vertical_rx_m=_ula(4, spacing, 2),
        fov_azimuth_rad=fov,
        fov_elevation_rad=fov,
        grids=make_grids((0.0, 8.0), (-5.0, 5.0), (-1.6, 2.4), (160, 200), (160, 80)),
        approximate=True,
        horizontal_tx_m=_ula(3, 4 * spacing, 0),
        vertical_tx_m=_ula(3, 4 * spacing, 2),
    )


PRESETS = {"lowres": _lowres, "rfpose": _rfpose, "ti77": _ti77, "hires": _hires}
"""Preset factories by name."""


def radar_preset(name: str) -> RadarConfig:
    """A validated preset.

    Raises:
      InputError: unknown preset.
    """
    if name not in PRESETS:
        raise InputError(f"unknown radar preset {name!r}; choose one of: {', '.join(PRESETS)}")
    return validate_radar(PRESETS[name]())
