"""From IF samples to heatmaps: windowed range FFT and near-field beamforming onto Cartesian grids.

For each pixel p of a view and each channel a (a transmitter and a receiver) of that view, the
round-trip delay tau_a(p) = (|p - tx_a| + |p - rx_a|) / c is exact (no far-field approximation). The range spectrum is
computed with a centred time index, so a tone's main lobe is real; it is sampled at the fractional
bin S tau_a(p) N_fft / fs by linear interpolation and phase-compensated with the IF phase at mid-chirp,
2 pi (f0 tau + S tau t_mid - S tau^2 / 2). The weighted sum over elements is normalised so that a
single point scatterer's pixel power equals its received power per antenna [W].

The renderer runs these steps on the device (``imaging.py``); this numpy version builds the pixel
tables it uploads and is the reference its tests compare against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.rf_render.radar import SPEED_OF_LIGHT_MPS, RadarConfig

FFT_OVERSAMPLING = 4
"""Zero padding factor of the range FFT."""

WINDOWS = ("hann", "rectangular")
"""Tapers of the range FFT and of the array sum: Hann (low sidelobes, main lobe twice as wide) or
rectangular (the c / 2B and lambda / aperture Rayleigh resolution, -13 dB sidelobes)."""


def window(name: str, n: int) -> np.ndarray:
    """[n] float64 taper ``name`` (one of ``WINDOWS``).

    Raises:
      InputError: unknown name.
    """
    if name == "hann":
        return np.hanning(n + 2)[1:-1]
    if name == "rectangular":
        return np.ones(n)
    raise InputError(f"unknown window {name!r}; choose one of: {', '.join(WINDOWS)}")


@dataclass(frozen=True)
class _ViewTables:
    antennas: np.ndarray  # [num_elements] indices into the IF's channel axis
    bin0: np.ndarray  # [num_pixels, num_elements] int64 lower FFT bin
    frac: np.ndarray  # [num_pixels, num_elements] float32 interpolation weight of bin0 + 1
    steer: np.ndarray  # [num_pixels, num_elements] complex64 weight * phase compensation / norm
    fov: np.ndarray  # [depth, cross] bool, inside the field of view and the unambiguous range


class Beamformer:
    """Precomputes per-view tables once; :meth:`view` then runs per batch of frames.

    The IF's channel axis holds the horizontal view's channels first, then the vertical view's.

    Args:
      radar: the radar.
      range_window: taper of the range FFT (``WINDOWS``).
      array_window: taper of the sum over a view's elements (``WINDOWS``).
    """

    def __init__(self, radar: RadarConfig, range_window: str = "hann", array_window: str = "hann"):
        self.radar = radar
        n = radar.num_samples
        self.n_fft = FFT_OVERSAMPLING * n
        self.window = window(range_window, n)
        self.array_window = array_window
        k = np.arange(self.n_fft)
        # Multiplying the FFT by exp(+j 2 pi k (n-1)/2 / n_fft) centres the time index.
        self._ramp = np.exp(2j * np.pi * k * ((n - 1) / 2) / self.n_fft).astype(np.complex64)
        self._t_mid = float((n - 1) / 2 / radar.sample_rate_hz)
        self.tables = {
            view: self.tables_for(getattr(radar.grids, view).pixel_points_m(), view)
            for view in ("horizontal", "vertical")
        }

    def tables_for(self, points_m: np.ndarray, view: str) -> _ViewTables:
        """Tables that image ``view`` at ``points_m`` [..., 3] (radar frame [m]), e.g. a polar grid
        or a target's exact position."""
        r = self.radar
        shape = np.shape(points_m)[:-1]
        pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        tx, rx = r.channels_m(view)
        num_h = r.num_channels("horizontal")
        antennas = np.arange(len(rx)) + (0 if view == "horizontal" else num_h)
        fov = r.fov_azimuth_rad if view == "horizontal" else r.fov_elevation_rad
        dist = np.linalg.norm(pts[:, None, :] - tx[None], axis=2) + np.linalg.norm(
            pts[:, None, :] - rx[None], axis=2
        )
        tau = dist / SPEED_OF_LIGHT_MPS
        kappa = r.slope_hz_per_s * tau * self.n_fft / r.sample_rate_hz
        bin0 = np.floor(kappa).astype(np.int64)
        valid_range = (bin0 + 1 < self.n_fft).all(axis=1)
        bin0 = np.clip(bin0, 0, self.n_fft - 2)
        cycles = r.start_frequency_hz * tau + r.slope_hz_per_s * tau * (self._t_mid - tau / 2)
        taper = window(self.array_window, len(antennas))
        norm = self.window.sum() * taper.sum()
        steer = taper[None, :] * np.exp(-2j * np.pi * cycles) / norm
        axis = 0 if view == "horizontal" else 2
        angle = np.arctan2(pts[:, axis], pts[:, 1])
        fov_mask = (np.abs(angle) <= fov) & valid_range & (pts[:, 1] > 0)
        return _ViewTables(
            antennas=np.asarray(antennas),
            bin0=bin0,
            frac=(kappa - np.floor(kappa)).astype(np.float32),
            steer=steer.astype(np.complex64),
            fov=fov_mask.reshape(shape),
        )

    def range_spectrum(self, iq: np.ndarray) -> np.ndarray:
        """[frames, antennas, n_fft] complex64 centred range spectra of IF samples [frames, antennas, N]."""
        spec = np.fft.fft(iq * self.window, n=self.n_fft, axis=-1)
        return (spec * self._ramp).astype(np.complex64)

    def field(
        self, spectrum: np.ndarray, view: str, tables: _ViewTables | None = None
    ) -> np.ndarray:
        """[frames, depth, cross] complex64 beamformed field [sqrt(W)] of one view from range
        spectra (or [frames, *points] at the points of ``tables`` from :meth:`tables_for`); 0 outside
        the field of view."""
        tab = self.tables[view] if tables is None else tables
        sub = spectrum[:, tab.antennas, :]  # [frames, elements, n_fft]
        elem = np.arange(len(tab.antennas))[None, :]
        lo = sub[:, elem, tab.bin0]  # [frames, pixels, elements]
        hi = sub[:, elem, tab.bin0 + 1]
        sampled = lo + tab.frac * (hi - lo)
        field = np.einsum("fpe,pe->fp", sampled, tab.steer).astype(np.complex64)
        field = field.reshape(len(spectrum), *tab.fov.shape)
        field[:, ~tab.fov] = 0.0
        return field

    def view(
        self, spectrum: np.ndarray, view: str, tables: _ViewTables | None = None
    ) -> np.ndarray:
        """[frames, depth, cross] float32 power [W] of one view (see :meth:`field`)."""
        f = self.field(spectrum, view, tables)
        return (f.real**2 + f.imag**2).astype(np.float32)
