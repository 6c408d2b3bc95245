"""IF synthesis from the traced paths: every recorded vertex's exact per-antenna delay summed into
IF samples (exact synthesis), or binned by delay per channel (binned synthesis) and the static
room's bins reused."""

from __future__ import annotations

import warp as wp

from rfworld.rf_render.kernels.geometry import HALF_F64, SECONDS_PER_METRE_F64, TWO_PI_F64
from rfworld.rf_render.kernels.options import KERNEL_OPTIONS

wp.set_module_options(KERNEL_OPTIONS)


@wp.func
def _f64(v: wp.vec3) -> wp.vec3d:
    return wp.vec3d(wp.float64(v[0]), wp.float64(v[1]), wp.float64(v[2]))


@wp.struct
class PathStart:
    """A recorded path's channel-independent part (float64): its last and first vertices [m] and
    its length [m] without the first leg from the tracing origin."""

    last: wp.vec3d
    first: wp.vec3d
    inner_length: wp.float64


@wp.func
def _path_start(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    row: int,
    slot: int,
    bounces: int,
    origin: wp.vec3,
) -> PathStart:
    """The path recorded in ``slot``, traced from ``origin``; its first vertex is at slot
    ``slot - slot % bounces``."""
    out = PathStart()
    out.last = _f64(hit_point[row, slot])
    out.first = _f64(hit_point[row, slot - slot % bounces])
    out.inner_length = wp.float64(hit_length[row, slot]) - wp.length(out.first - _f64(origin))
    return out


@wp.func
def _tx_length(path: PathStart, tx: wp.vec3) -> wp.float64:
    """Length [m] (float64) of ``path`` from transmitter ``tx`` to its last vertex: its first
    vertex re-measured from ``tx``."""
    return path.inner_length + wp.length(path.first - _f64(tx))


@wp.func
def _rx_delay(path: PathStart, tx_length: wp.float64, rx: wp.vec3) -> wp.float64:
    """Exact delay [s] (float64) of ``path``, ``tx_length`` [m] long to its last vertex
    (:func:`_tx_length`), with that vertex connected to receiver ``rx``."""
    return (tx_length + wp.length(path.last - _f64(rx))) * SECONDS_PER_METRE_F64


@wp.func
def _delay(path: PathStart, tx: wp.vec3, rx: wp.vec3) -> wp.float64:
    """Exact delay [s] (float64) of ``path`` from transmitter ``tx`` to receiver ``rx``."""
    return _rx_delay(path, _tx_length(path, tx), rx)


@wp.func
def _channel_delay(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    row: int,
    slot: int,
    bounces: int,
    origin: wp.vec3,
    tx: wp.vec3,
    rx: wp.vec3,
) -> wp.float64:
    """Exact delay [s] (float64) of the path recorded in ``slot`` from ``tx`` to ``rx``."""
    return _delay(_path_start(hit_point, hit_length, row, slot, bounces, origin), tx, rx)


@wp.func
def _residual_phase_noise(
    phase_noise: wp.array3d(dtype=float), row: int, n: int, tau: float, tau_step: float
) -> float:
    """phi(t_n) - phi(t_n - tau) [rad] by linear interpolation of the row's table
    [rows, samples, steps + 1], tabulated at delays m * ``tau_step``."""
    x = tau / tau_step
    last = phase_noise.shape[2] - 1
    m = wp.min(int(x), last - 1)
    w = wp.min(x - float(m), 1.0)
    return phase_noise[row, n, m] * (1.0 - w) + phase_noise[row, n, m + 1] * w


@wp.func
def _cycles_to_phase(cycles: wp.float64) -> float:
    """Phase [rad] in [0, 2 pi) of a (large) number of cycles."""
    return wp.float32(TWO_PI_F64 * (cycles - wp.floor(cycles)))


@wp.func
def cmul(a: wp.vec2, b: wp.vec2) -> wp.vec2:
    return wp.vec2(a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


@wp.func
def _phasor(phase: float) -> wp.vec2:
    return wp.vec2(wp.cos(phase), wp.sin(phase))


@wp.kernel
def synthesize_if(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
    bounces: int,
    origin: wp.vec3,
    tx: wp.array(dtype=wp.vec3),
    rx: wp.array(dtype=wp.vec3),
    start_frequency: wp.float64,
    slope: wp.float64,
    sample_period: wp.float64,
    phase_noise: wp.array3d(dtype=float),
    tau_step: float,
    out: wp.array3d(dtype=wp.vec2),
):
    """IF sample [row, channel, sample]: the sum over recorded vertices of
    a exp(j 2 pi (f0 tau + S tau t - S tau^2/2) + j dphi(t, tau)), tau each channel's exact delay.

    One thread per output sample, summing in slot order: deterministic; suits GPUs. ``tau_step``
    <= 0: no phase noise (``phase_noise`` unused).
    """
    f, a, n = wp.tid()
    t = wp.float64(n) * sample_period
    tx_a = tx[a]
    rx_a = rx[a]
    acc = wp.vec2(0.0, 0.0)
    for r in range(hit_amplitude.shape[1]):
        c = hit_amplitude[f, r]
        if c[0] == 0.0 and c[1] == 0.0:
            continue
        tau = _channel_delay(hit_point, hit_length, f, r, bounces, origin, tx_a, rx_a)
        phase = _cycles_to_phase(start_frequency * tau + slope * tau * (t - HALF_F64 * tau))
        if tau_step > 0.0:
            phase += _residual_phase_noise(phase_noise, f, n, wp.float32(tau), tau_step)
        acc += cmul(c, _phasor(phase))
    out[f, a, n] = acc


@wp.kernel
def synthesize_if_by_antenna(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
    bounces: int,
    origin: wp.vec3,
    tx: wp.array(dtype=wp.vec3),
    rx: wp.array(dtype=wp.vec3),
    start_frequency: wp.float64,
    slope: wp.float64,
    sample_period: wp.float64,
    phase_noise: wp.array3d(dtype=float),
    tau_step: float,
    out: wp.array3d(dtype=wp.vec2),
):
    """The same sum as :func:`synthesize_if`, one thread per (row, channel); suits CPUs.

    Per vertex, the phase at sample 0 and the per-sample rotation exp(j 2 pi S tau / fs) are computed
    once and the samples follow by complex multiplication. ``out`` must be zeroed before the launch.
    """
    f, a = wp.tid()
    tx_a = tx[a]
    rx_a = rx[a]
    num_samples = out.shape[2]
    for r in range(hit_amplitude.shape[1]):
        c = hit_amplitude[f, r]
        if c[0] == 0.0 and c[1] == 0.0:
            continue
        tau = _channel_delay(hit_point, hit_length, f, r, bounces, origin, tx_a, rx_a)
        v = cmul(c, _phasor(_cycles_to_phase(start_frequency * tau - HALF_F64 * slope * tau * tau)))
        rot = _phasor(_cycles_to_phase(slope * tau * sample_period))
        for n in range(num_samples):
            if tau_step > 0.0:
                noise = _phasor(_residual_phase_noise(phase_noise, f, n, wp.float32(tau), tau_step))
                out[f, a, n] = out[f, a, n] + cmul(v, noise)
            else:
                out[f, a, n] = out[f, a, n] + v
            v = cmul(v, rot)


@wp.struct
class DelayBinning:
    """What binned IF synthesis needs besides the paths: the paths' vertices per sequence K
    (``bounces``); the tracing origin, the channels' transmitters and receivers [m] (radar frame);
    start frequency f0 [Hz], slope S [Hz/s], mid-chirp time [s], delay bin [s] and its
    reciprocal [1/s] (:func:`delay_binning` fills both)."""

    bounces: int
    origin: wp.vec3
    tx: wp.array(dtype=wp.vec3)
    rx: wp.array(dtype=wp.vec3)
    start_frequency: wp.float64
    slope: wp.float64
    t_mid: wp.float64
    bin_delay: wp.float64
    bin_rate: wp.float64  # 1 / bin_delay [1/s]


def delay_binning(
    bounces: int,
    origin: wp.vec3,
    tx: wp.array,
    rx: wp.array,
    start_frequency_hz: float,
    slope_hz_per_s: float,
    t_mid_s: float,
    bin_delay_s: float,
) -> DelayBinning:
    """The :class:`DelayBinning` of these inputs (its ``bin_rate`` the reciprocal of
    ``bin_delay_s``)."""
    out = DelayBinning()
    out.bounces, out.origin, out.tx, out.rx = bounces, origin, tx, rx
    out.start_frequency, out.slope = start_frequency_hz, slope_hz_per_s
    out.t_mid, out.bin_delay, out.bin_rate = t_mid_s, bin_delay_s, 1.0 / bin_delay_s
    return out


@wp.func
def _bin_vertex(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    c: wp.vec2,
    row: int,
    slot: int,
    binning: DelayBinning,
    bins: wp.array3d(dtype=wp.vec2),
    out_row: int,
):
    """Adds the vertex in ``slot`` of ``row``, amplitude ``c`` (nothing if 0), to every
    channel's delay bins of row ``out_row`` (see :func:`bin_delays`)."""
    if c[0] == 0.0 and c[1] == 0.0:
        return
    num_bins = bins.shape[2]
    b = binning
    path = _path_start(hit_point, hit_length, row, slot, b.bounces, b.origin)  # every channel's
    tx = b.tx[0]
    tx_length = _tx_length(path, tx)
    for a in range(bins.shape[1]):
        t = b.tx[a]
        if t[0] != tx[0] or t[1] != tx[1] or t[2] != tx[2]:  # channels share transmitters:
            tx = t  # each one's leg is measured once
            tx_length = _tx_length(path, tx)
        tau = _rx_delay(path, tx_length, b.rx[a])
        k = int(tau * b.bin_rate + HALF_F64)
        if k < num_bins:
            delta = tau - wp.float64(k) * b.bin_delay
            cycles = b.start_frequency * tau - HALF_F64 * b.slope * tau * tau
            cycles += b.slope * delta * b.t_mid
            wp.atomic_add(bins, out_row, a, k, cmul(c, _phasor(_cycles_to_phase(cycles))))


@wp.kernel
def bin_delays(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
    binning: DelayBinning,
    bins: wp.array3d(dtype=wp.vec2),
):
    """Delay histogram [row, channel, bin] of the recorded vertices, for binned IF synthesis.

    A vertex of delay tau = k dtau + delta (k the nearest bin, ``binning.bin_delay`` dtau = 1 /
    (M S T), M bins) adds a exp(j 2 pi (f0 tau - S tau^2 / 2 + S delta t_mid)): exact carrier
    phase, the beat phase S delta t taken at mid-chirp. The IF is then sum_k bins[k] exp(j 2 pi k
    n / M), an inverse DFT, with a phase error at most pi S dtau T_chirp / 2 = pi N / (2 M) at the
    chirp's ends. ``bins`` must be zeroed; float atomics make the sum order, so the last bits,
    vary on CUDA unless ``wp.config.deterministic`` is set.
    """
    f, r = wp.tid()
    _bin_vertex(hit_point, hit_length, hit_amplitude[f, r], f, r, binning, bins, f)


@wp.kernel
def bin_listed(
    items: wp.array(dtype=wp.vec3i),
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_length: wp.array2d(dtype=float),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
    row_cache: wp.array(dtype=wp.int32),
    grid_rays: int,
    static_point: wp.array2d(dtype=wp.vec3),
    static_length: wp.array2d(dtype=float),
    static_amplitude: wp.array2d(dtype=wp.vec2),
    slots: int,
    binning: DelayBinning,
    bins: wp.array3d(dtype=wp.vec2),
):
    """Thread (i, s): item i = (row, ray, sequences) was traced again with the row's bodies in
    the choice sequences whose bits ``sequences`` sets, its slots at ray i of row 0 of the
    ``hit_*`` arrays: if slot s belongs to one of them (sequence s // K, K = ``binning.bounces``),
    adds it to the row's delay bins and, for a ray of the field of view's grid, takes away the
    same slot of the ray's trace without bodies (ray ``ray`` of row ``row_cache[row]`` of the
    ``static_*`` arrays), which the bins hold; neither where the two are the same vertex (the
    flags are conservative: where a sequence's queries miss the bodies, it is traced again to the
    same bits)."""
    i, s = wp.tid()  # s < ``slots``, the slots per ray
    if ((items[i][2] >> (s // binning.bounces)) & 1) == 0:
        return  # a sequence the bodies leave as it was
    row = items[i][0]
    ray = items[i][1]
    new = i * slots + s
    c = hit_amplitude[0, new]
    if ray < grid_rays:
        cache = row_cache[row]
        old = ray * slots + s
        was = static_amplitude[cache, old]
        if (
            c == was
            and hit_length[0, new] == static_length[cache, old]
            and hit_point[0, new] == static_point[cache, old]
        ):
            return  # the bodies left this vertex as it was: adding it and taking it away cancel
        _bin_vertex(static_point, static_length, -was, cache, old, binning, bins, row)
    _bin_vertex(hit_point, hit_length, c, 0, new, binning, bins, row)


@wp.kernel
def copy_static_bins(
    row_cache: wp.array(dtype=wp.int32),
    static_bins: wp.array3d(dtype=wp.vec2),
    bins: wp.array3d(dtype=wp.vec2),
):
    """bins[row] = static_bins[row_cache[row]]: each row starts from its room's bins without
    bodies."""
    row, a, k = wp.tid()
    bins[row, a, k] = static_bins[row_cache[row], a, k]
