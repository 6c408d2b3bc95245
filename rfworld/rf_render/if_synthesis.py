"""IF synthesis on the host side of a launch: phase noise tables, exact or binned synthesis with
thermal noise into the launch's IF, and the IF of given paths (``if_from_paths``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import warp as wp

from rfworld.rf_render.device import check_device
from rfworld.rf_render.imaging import complex_array, fft_rows, take_samples
from rfworld.rf_render.kernels.synthesis import (
    bin_delays,
    bin_listed,
    copy_static_bins,
    synthesize_if,
    synthesize_if_by_antenna,
)
from rfworld.rf_render.radar import RadarConfig
from rfworld.rf_render.scene import RadarPose

if TYPE_CHECKING:
    from rfworld.rf_render.launches import _Segment

PHASE_NOISE_STEPS = 16
"""Delays at which the residual phase noise is tabulated, over the IF band's longest delay."""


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
    tx, rx = channels_m(radar)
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
    return complex_of(out.numpy())


def channels_m(radar: RadarConfig) -> tuple[np.ndarray, np.ndarray]:
    """Transmitter and receiver [channels, 3] [m], radar frame: the horizontal view's channels,
    then the vertical view's."""
    (th, rh), (tv, rv) = radar.channels_m("horizontal"), radar.channels_m("vertical")
    return np.concatenate([th, tv]), np.concatenate([rh, rv])


def power_of(field: np.ndarray) -> np.ndarray:
    """float32 |field|^2."""
    return (field.real**2 + field.imag**2).astype(np.float32)


def complex_of(iq: np.ndarray) -> np.ndarray:
    """complex64 from Warp's (re, im) pairs [..., 2]."""
    return (iq[..., 0] + 1j * iq[..., 1]).astype(np.complex64)


class Synthesis:
    """The renderer's IF synthesis of a launch's traced rows; mixed into ``Renderer``."""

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
