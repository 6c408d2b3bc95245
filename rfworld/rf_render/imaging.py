"""On-device imaging in Warp: IF samples from delay bins, thermal noise, the windowed range FFT and
near-field beamforming onto the view grids, so a launch's rows never visit the host before they
are heatmaps.

Each step computes what the numpy reference :class:`rfworld.rf_render.heatmap.Beamformer` does
(the tests compare the two): the range spectrum of a channel is the FFT of its windowed IF zero-padded
to ``n_fft`` samples, multiplied by the centring ramp; a pixel's field is the sum over its view's
elements of the spectrum sampled at the pixel's fractional bin (linear interpolation) times the
steering weight (0 outside the field of view). FFTs are Warp tile FFTs (cuFFTDx on CUDA), one tile
per (row, channel), so sizes must be powers of two.

Shapes: R rows (frames x chirps of a launch), A channels (horizontal view's, then vertical's),
N samples, M delay bins, P pixels of a view, E elements of a view.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import warp as wp

from rfworld.rf_render.heatmap import Beamformer, _ViewTables
from rfworld.rf_render.kernels.synthesis import cmul


def fft_block_dim(size: int) -> int:
    """Threads per tile FFT of ``size`` points: 16 points per thread, 32 to 256 threads."""
    return min(256, max(32, size // 16))


@functools.cache
def row_fft(size: int, inverse: bool):
    """Kernel transforming each row of an array2d [rows, size] of (re, im) in place, unnormalised
    (numpy's ``fft``, or ``ifft`` times ``size``); launch with ``wp.launch_tiled(dim=[rows])``."""

    @wp.kernel(module="unique", enable_backward=False)
    def fft_rows(x: wp.array2d(dtype=wp.vec2)):
        i = wp.tid()
        t = wp.tile_load(x, shape=(1, size), offset=(i, 0))
        if wp.static(inverse):
            wp.tile_ifft(t)
        else:
            wp.tile_fft(t)
        wp.tile_store(x, t, offset=(i, 0))

    return fft_rows


@wp.kernel(enable_backward=False)
def take_samples(
    source: wp.array3d(dtype=wp.vec2),
    first_row: int,
    sigma: float,
    seed: int,
    iq: wp.array3d(dtype=wp.vec2),
):
    """iq[r, a, n] = source[r, a, n] + complex Gaussian noise of ``sigma`` per part [sqrt(W)].

    ``source`` may be longer than ``iq`` along samples (the inverse-FFT'd delay bins, whose first N
    entries are the IF) or be ``iq`` itself. The noise of a sample depends only on ``seed`` and its
    (row of the sequence, channel, sample) index, so it does not change with the launch size.
    """
    r, a, n = wp.tid()
    v = source[r, a, n]
    if sigma > 0.0:
        index = ((first_row + r) * iq.shape[1] + a) * iq.shape[2] + n
        state = wp.rand_init(seed, index)
        v = v + wp.vec2(sigma * wp.randn(state), sigma * wp.randn(state))
    iq[r, a, n] = v


@wp.kernel(enable_backward=False)
def window_pad(
    iq: wp.array3d(dtype=wp.vec2),
    taper: wp.array(dtype=float),
    padded: wp.array2d(dtype=wp.vec2),
):
    """padded[r * A + a, k] = iq[r, a, k] taper[k] for k < N, else 0 (k < n_fft)."""
    r, a, k = wp.tid()
    v = wp.vec2(0.0, 0.0)
    if k < iq.shape[2]:
        v = iq[r, a, k] * taper[k]
    padded[r * iq.shape[1] + a, k] = v


@wp.kernel(enable_backward=False)
def beamform(
    spectra: wp.array2d(dtype=wp.vec2),
    num_channels: int,
    ramp: wp.array(dtype=wp.vec2),
    antennas: wp.array(dtype=int),
    bin0: wp.array2d(dtype=int),
    frac: wp.array2d(dtype=float),
    steer: wp.array2d(dtype=wp.vec2),
    field: wp.array2d(dtype=wp.vec2),
):
    """field[r, p] = sum_e steer[p, e] (lo + frac (hi - lo)), lo and hi the centred spectrum of
    row r's element e at bins bin0[p, e] and bin0[p, e] + 1 [sqrt(W)]."""
    r, p = wp.tid()
    acc = wp.vec2(0.0, 0.0)
    for e in range(antennas.shape[0]):
        row = r * num_channels + antennas[e]
        b = bin0[p, e]
        lo = cmul(spectra[row, b], ramp[b])
        hi = cmul(spectra[row, b + 1], ramp[b + 1])
        acc = acc + cmul(lo + frac[p, e] * (hi - lo), steer[p, e])
    field[r, p] = acc


@wp.kernel(enable_backward=False)
def chirp_mean_power(field: wp.array2d(dtype=wp.vec2), chirps: int, power: wp.array2d(dtype=float)):
    """power[f, p] = mean over the frame's chirps of |field[f chirps + c, p]|^2 [W]."""
    f, p = wp.tid()
    total = wp.float32(0.0)
    for c in range(chirps):
        v = field[f * chirps + c, p]
        total += v[0] * v[0] + v[1] * v[1]
    power[f, p] = total / float(chirps)


@dataclass(frozen=True)
class DeviceTables:
    """One view's beamforming tables on a device (from :class:`heatmap._ViewTables`).

    Attributes:
      antennas: [E] int32 channel indices.
      bin0: [P, E] int32 lower FFT bin.
      frac: [P, E] float32 interpolation weight of bin0 + 1.
      steer: [P, E] (re, im) steering weight, 0 outside the field of view.
      shape: the view grid's (depth, cross) or the points' shape.
    """

    antennas: wp.array
    bin0: wp.array
    frac: wp.array
    steer: wp.array
    shape: tuple[int, ...]

    @property
    def num_pixels(self) -> int:
        return self.bin0.shape[0]


def complex_array(z: np.ndarray, device) -> wp.array:
    """A complex numpy array as a Warp array of float32 (re, im) pairs on ``device``."""
    pairs = np.stack([np.real(z), np.imag(z)], axis=-1).astype(np.float32)
    return wp.array(pairs, dtype=wp.vec2, device=device)


def upload_tables(tables: _ViewTables, device) -> DeviceTables:
    """Copies a view's tables to ``device``, folding the field-of-view mask into the weights."""
    steer = tables.steer * tables.fov.reshape(-1)[:, None]
    return DeviceTables(
        antennas=wp.array(tables.antennas.astype(np.int32), dtype=int, device=device),
        bin0=wp.array(tables.bin0.astype(np.int32), dtype=int, device=device),
        frac=wp.array(tables.frac.astype(np.float32), dtype=float, device=device),
        steer=complex_array(steer, device),
        shape=tuple(tables.fov.shape),
    )


class DeviceImager:
    """Range spectra and beamformed fields of a launch's IF rows, on the IF's device.

    Args:
      beamformer: the numpy reference whose window, FFT size and ramp are used.
      rows: rows per launch (frames x chirps).
      num_channels: channels of the IF (both views).
      device: Warp device.
    """

    def __init__(self, beamformer: Beamformer, rows: int, num_channels: int, device):
        n_fft = beamformer.n_fft
        if n_fft & (n_fft - 1):
            raise ValueError(f"the range FFT size must be a power of two (got {n_fft})")
        self.device = device
        self.num_channels = num_channels
        self._taper = wp.array(beamformer.window.astype(np.float32), dtype=float, device=device)
        self._ramp = complex_array(beamformer._ramp, device)
        self._spectra = wp.zeros((rows * num_channels, n_fft), dtype=wp.vec2, device=device)

    def spectra(self, iq: wp.array, count: int) -> wp.array:
        """Centring-free range spectra [count * A, n_fft] of the first ``count`` rows of
        ``iq`` [R, A, N] (the ramp is applied when sampling them)."""
        n_fft = self._spectra.shape[1]
        wp.launch(
            window_pad,
            dim=(count, self.num_channels, n_fft),
            inputs=[iq, self._taper],
            outputs=[self._spectra],
            device=self.device,
        )
        fft_rows(self._spectra, inverse=False, rows=count * self.num_channels)
        return self._spectra

    def field(self, spectra: wp.array, count: int, tables: DeviceTables, out: wp.array) -> None:
        """Fills ``out`` [>= count, P] with the beamformed field of the first ``count`` rows."""
        wp.launch(
            beamform,
            dim=(count, tables.num_pixels),
            inputs=[
                spectra,
                self.num_channels,
                self._ramp,
                tables.antennas,
                tables.bin0,
                tables.frac,
                tables.steer,
            ],
            outputs=[out],
            device=self.device,
        )


def fft_rows(x: wp.array, inverse: bool, rows: int | None = None) -> None:
    """Unnormalised FFT (numpy's ``fft``) or inverse FFT (numpy's ``ifft`` x size) of the first
    ``rows`` (default: all) rows of ``x`` [rows, size], in place."""
    wp.launch_tiled(
        row_fft(x.shape[1], inverse=inverse),
        dim=[x.shape[0] if rows is None else rows],
        inputs=[x],
        block_dim=fft_block_dim(x.shape[1]),
        device=x.device,
    )
