"""From IF samples to heatmaps: windowed range FFT and near-field beamforming onto Cartesian grids.

For each pixel p of a view and each element a of that view's array, the round-trip delay
tau_a(p) = (|p - tx| + |p - rx_a|) / c is exact (no far-field approximation). The range spectrum is
computed with a centred time index, so a tone's main lobe is real; it is sampled at the fractional
bin S tau_a(p) N_fft / fs by linear interpolation and phase-compensated with the IF phase at mid-chirp,
2 pi (f0 tau + S tau t_mid - S tau^2 / 2). The weighted sum over elements is normalised so that a
single point scatterer's pixel power equals its received power per antenna [W].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.rf_render.grid import ViewGrid
from rfworld.rf_render.radar import SPEED_OF_LIGHT_MPS, RadarConfig

FFT_OVERSAMPLING = 4
"""Zero padding factor of the range FFT."""


@dataclass(frozen=True)
class _ViewTables:
    antennas: np.ndarray  # [num_elements] indices into the IF's antenna axis
    bin0: np.ndarray  # [num_pixels, num_elements] int64 lower FFT bin
    frac: np.ndarray  # [num_pixels, num_elements] float32 interpolation weight of bin0 + 1
    steer: np.ndarray  # [num_pixels, num_elements] complex64 weight * phase compensation / norm
    fov: np.ndarray  # [depth, cross] bool, inside the field of view and the unambiguous range


class Beamformer:
    """Precomputes per-view tables once; :meth:`heatmaps` then runs per batch of frames.

    The IF's antenna axis holds the horizontal array's elements first, then the vertical array's.
    """

    def __init__(self, radar: RadarConfig):
        self.radar = radar
        n = radar.num_samples
        self.n_fft = FFT_OVERSAMPLING * n
        self.window = np.hanning(n + 2)[1:-1].astype(np.float64)
        k = np.arange(self.n_fft)
        # Multiplying the FFT by exp(+j 2 pi k (n-1)/2 / n_fft) centres the time index.
        self._ramp = np.exp(2j * np.pi * k * ((n - 1) / 2) / self.n_fft).astype(np.complex64)
        self._t_mid = float((n - 1) / 2 / radar.sample_rate_hz)
        tx = np.asarray(radar.tx_position_m, dtype=np.float64)
        num_h = len(radar.horizontal_rx_m)
        self.tables = {
            "horizontal": self._tables(
                radar.grids.horizontal,
                tx,
                radar.array_m("horizontal"),
                np.arange(num_h),
                radar.fov_azimuth_rad,
            ),
            "vertical": self._tables(
                radar.grids.vertical,
                tx,
                radar.array_m("vertical"),
                num_h + np.arange(len(radar.vertical_rx_m)),
                radar.fov_elevation_rad,
            ),
        }

    def _tables(self, grid: ViewGrid, tx, rx, antennas, fov) -> _ViewTables:
        r = self.radar
        pts = grid.pixel_points_m().reshape(-1, 3)
        dist = np.linalg.norm(pts - tx, axis=1)[:, None] + np.linalg.norm(
            pts[:, None, :] - rx[None], axis=2
        )
        tau = dist / SPEED_OF_LIGHT_MPS
        kappa = r.slope_hz_per_s * tau * self.n_fft / r.sample_rate_hz
        bin0 = np.floor(kappa).astype(np.int64)
        valid_range = (bin0 + 1 < self.n_fft).all(axis=1)
        bin0 = np.clip(bin0, 0, self.n_fft - 2)
        cycles = r.start_frequency_hz * tau + r.slope_hz_per_s * tau * (self._t_mid - tau / 2)
        taper = np.hanning(len(antennas) + 2)[1:-1]
        norm = self.window.sum() * taper.sum()
        steer = taper[None, :] * np.exp(-2j * np.pi * cycles) / norm
        axis = 0 if grid.view == "horizontal" else 2
        angle = np.arctan2(pts[:, axis], pts[:, 1])
        fov_mask = (np.abs(angle) <= fov) & valid_range & (pts[:, 1] > 0)
        return _ViewTables(
            antennas=np.asarray(antennas),
            bin0=bin0,
            frac=(kappa - np.floor(kappa)).astype(np.float32),
            steer=steer.astype(np.complex64),
            fov=fov_mask.reshape(grid.shape),
        )

    def range_spectrum(self, iq: np.ndarray) -> np.ndarray:
        """[frames, antennas, n_fft] complex64 centred range spectra of IF samples [frames, antennas, N]."""
        spec = np.fft.fft(iq * self.window, n=self.n_fft, axis=-1)
        return (spec * self._ramp).astype(np.complex64)

    def view(self, spectrum: np.ndarray, view: str) -> np.ndarray:
        """[frames, depth, cross] float32 power [W] of one view from range spectra."""
        tab = self.tables[view]
        grid = getattr(self.radar.grids, view)
        sub = spectrum[:, tab.antennas, :]  # [frames, elements, n_fft]
        elem = np.arange(len(tab.antennas))[None, :]
        lo = sub[:, elem, tab.bin0]  # [frames, pixels, elements]
        hi = sub[:, elem, tab.bin0 + 1]
        sampled = lo + tab.frac * (hi - lo)
        field = np.einsum("fpe,pe->fp", sampled, tab.steer)
        power = (field.real**2 + field.imag**2).astype(np.float32)
        power = power.reshape(len(spectrum), *grid.shape)
        power[:, ~tab.fov] = 0.0
        return power
