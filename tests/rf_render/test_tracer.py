"""The tracer's cell integral against a brute-force integral over the ray's cell, its ray
geometry's trig against float64, and its segment-box test against a distance minimisation."""

import numpy as np
import warp as wp

from rfworld.rf_render.device import check_device
from rfworld.rf_render.kernels.geometry import asin64, atan2_64, cos64, sin64
from rfworld.rf_render.kernels.queries import leg_meets_boxes
from rfworld.rf_render.kernels.scattering import cell_sample

WAVELENGTH_M = 0.05
K = 2 * np.pi / WAVELENGTH_M  # [rad/m]


@wp.kernel
def _samples(
    kq: wp.array(dtype=wp.vec3),
    n: wp.vec3,
    d: wp.array(dtype=wp.vec3),
    cos_i: wp.array(dtype=float),
    distance: wp.array(dtype=float),
    step_az: wp.array(dtype=wp.vec3),
    step_el: wp.array(dtype=wp.vec3),
    to_centre: wp.array(dtype=wp.vec2),
    taper: float,
    k: float,
    weight: wp.array(dtype=float),
    shift: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    c = cell_sample(
        kq[i],
        n,
        d[i],
        cos_i[i],
        distance[i],
        step_az[i],
        step_el[i],
        to_centre[i],
        1.0,
        100.0,  # a face far larger than any footprint here
        k / distance[i],  # the monostatic path's curvature k (1 / s + 1 / s) / 2
        taper,
    )
    weight[i] = c.weight
    shift[i] = c.shift


def _direction(az, el):
    return np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], axis=-1)


def _plane_hit(d, n, offset):
    """Distance [m] along unit directions ``d`` [..., 3] from the origin to the plane n.x = offset."""
    return offset / (d @ n)


def _run(n, offset, cell, centre, jitters, taper=0.0):
    """The kernel's weight and shifted path length for each jitter of one cell (monostatic, the
    radar at the origin looking along +y)."""
    da, de = cell
    az = centre[0] + (np.asarray(jitters)[:, 0] - 0.5) * da
    el = centre[1] + (np.asarray(jitters)[:, 1] - 0.5) * de
    d = _direction(az, el)
    t = _plane_hit(d, n, offset)
    cos_el = np.hypot(d[:, 0], d[:, 1])
    step_az = np.stack([d[:, 1], -d[:, 0], 0 * d[:, 0]], -1) * da
    step_el = np.stack([-d[:, 2] * d[:, 0] / cos_el, -d[:, 2] * d[:, 1] / cos_el, cos_el], -1) * de
    to_centre = 0.5 - np.asarray(jitters)
    dev = check_device("cpu")
    f32 = {"dtype": wp.vec3, "device": dev}  # vec3 arrays
    weight = wp.zeros(len(d), dtype=float, device=dev)
    shift = wp.zeros(len(d), **f32)
    wp.launch(
        _samples,
        dim=len(d),
        inputs=[
            wp.array((K * 2 * d).astype(np.float32), **f32),
            wp.vec3(*n.astype(np.float32)),
            wp.array(d.astype(np.float32), **f32),
            wp.array((-(d @ n)).astype(np.float32), dtype=float, device=dev),
            wp.array(t.astype(np.float32), dtype=float, device=dev),
            wp.array(step_az.astype(np.float32), **f32),
            wp.array(step_el.astype(np.float32), **f32),
            wp.array(to_centre.astype(np.float32), dtype=wp.vec2, device=dev),
            float(taper),
            float(K),
        ],
        outputs=[weight, shift],
        device=dev,
    )
    s = shift.numpy().astype(np.float64)
    p = d * t[:, None] + s
    # The renderer's path: the vertex length t + d . shift, then back to the receiver.
    length = t + np.sum(d * s, axis=1) + np.linalg.norm(p, axis=1)
    return weight.numpy(), length, s


def _brute_force(n, offset, cell, centre, m=200):
    """Mean of exp(j k L) over the cell's solid angle, on an m x m grid of directions."""
    da, de = cell
    u = (np.arange(m) + 0.5) / m - 0.5
    az, el = np.meshgrid(centre[0] + u * da, centre[1] + u * de, indexing="ij")
    d = _direction(az, el)
    length = 2 * _plane_hit(d, n, offset)
    return np.sum(np.cos(el) * np.exp(1j * K * length)) / np.sum(np.cos(el))


def test_a_cell_on_one_face_gives_the_cells_integral_whatever_the_jitter():
    """A flat face 3 m from the radar at 0, 25 and 40 deg incidence, a 2 x 1.5 mrad cell: for 12
    jitters the weight times the phase of the shifted vertex's path equals the brute-force mean of
    exp(j k L) over the cell within 1 % (0.05-0.13 % on a 2-core CPU), and the vertex stays on the
    face; the jittered ray's own phase is off by more than 20 % at 40 deg (67 %)."""
    rng = np.random.default_rng(3)
    jitters = rng.random((12, 2))
    cell = (2.0e-3, 1.5e-3)
    for incidence_deg in (0.0, 25.0, 40.0):
        a = np.radians(incidence_deg)
        n = np.array([-np.sin(a), -np.cos(a), 0.0])  # faces the radar, turned about z
        offset = -3.0 * np.cos(a)  # n . x = offset at the foot of the perpendicular
        centre = (0.0, 0.05)
        truth = _brute_force(n, offset, cell, centre)
        weight, length, shift = _run(n, offset, cell, centre, jitters)
        got = weight * np.exp(1j * K * length)
        assert np.max(np.abs(got - truth)) < 0.01 * abs(truth), incidence_deg
        assert np.max(np.abs(shift @ n)) < 1e-5  # along the face
        raw = np.exp(
            1j * K * 2 * _plane_hit(_direction(*_jittered(centre, cell, jitters)), n, offset)
        )
        if incidence_deg == 40.0:
            assert np.max(np.abs(raw - truth)) > 0.2 * abs(truth)


def _jittered(centre, cell, jitters):
    """Azimuth and elevation [rad] of the rays at ``jitters`` [rays, 2] in the cell."""
    return (
        centre[0] + (jitters[:, 0] - 0.5) * cell[0],
        centre[1] + (jitters[:, 1] - 0.5) * cell[1],
    )


def test_a_cell_of_many_phase_cycles_keeps_its_jittered_point_and_the_taper():
    """At 80 deg incidence the phase turns by more than 2 pi across the cell: the sample is the
    ray's own point with the Gaussian taper (no lattice to alias)."""
    a = np.radians(80.0)
    n = np.array([-np.sin(a), -np.cos(a), 0.0])
    weight, _, shift = _run(
        n, -3.0 * np.cos(a), (2e-2, 2e-2), (0.0, 0.0), [[0.3, 0.7]], taper=0.123
    )
    assert np.isclose(weight[0], 0.123, rtol=1e-6)
    assert np.all(shift == 0.0)


@wp.kernel
def _trig(x: wp.array(dtype=float), y: wp.array(dtype=float), out: wp.array2d(dtype=float)):
    i = wp.tid()
    out[i, 0] = sin64(x[i])
    out[i, 1] = cos64(x[i])
    out[i, 2] = atan2_64(y[i], x[i])
    out[i, 3] = asin64(wp.clamp(y[i], -1.0, 1.0))


def test_ray_geometry_trig_is_the_float64_result_rounded_to_float32():
    """The tracer's sin, cos, atan2 and asin for ray directions are numpy's float64 functions of
    the float32 inputs, rounded once to float32, on every device present: what makes a CPU and a
    CUDA render start their body rays in the same float32 directions."""
    rng = np.random.default_rng(7)
    x = rng.uniform(-np.pi, np.pi, 4096).astype(np.float32)
    y = rng.uniform(-1.0, 1.0, 4096).astype(np.float32)
    x64, y64 = x.astype(np.float64), y.astype(np.float64)
    want = np.stack(
        [np.sin(x64), np.cos(x64), np.arctan2(y64, x64), np.arcsin(y64)], axis=1
    ).astype(np.float32)
    for name in ["cpu"] + (["cuda"] if wp.is_cuda_available() else []):
        dev = check_device(name)
        out = wp.zeros((len(x), 4), dtype=float, device=dev)
        args = [wp.array(x, dtype=float, device=dev), wp.array(y, dtype=float, device=dev)]
        wp.launch(_trig, dim=len(x), inputs=args, outputs=[out], device=dev)
        np.testing.assert_array_equal(out.numpy(), want, err_msg=name)


@wp.kernel
def _legs_meet(
    a: wp.array(dtype=wp.vec3),
    b: wp.array(dtype=wp.vec3),
    lo: wp.array2d(dtype=wp.vec3),
    hi: wp.array2d(dtype=wp.vec3),
    out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    out[i] = wp.where(leg_meets_boxes(a[i], b[i], lo, hi, i, lo.shape[1]), 1, 0)


def _segment_box_distance(a, b, lo, hi):
    """[m] Distance (float64) from each segment a-b [..., 3] to its box [lo, hi] [..., 3]: the
    distance from a + t (b - a) to the box is convex in t, so a golden-section search over [0, 1]
    finds its least; and the depth [m] of the segment's deepest point inside the box (the largest
    least distance to a face, negative outside), sampled at 257 points."""

    def f(t):
        p = a + t[..., None] * (b - a)
        return np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=-1)

    g = (np.sqrt(5.0) - 1.0) / 2.0
    x0, x1 = np.zeros(a.shape[:-1]), np.ones(a.shape[:-1])
    for _ in range(60):
        m0, m1 = x1 - g * (x1 - x0), x0 + g * (x1 - x0)
        left = f(m0) <= f(m1)
        x0, x1 = np.where(left, x0, m0), np.where(left, m1, x1)
    ends = np.minimum(f(np.zeros_like(x0)), f(np.ones_like(x0)))
    distance = np.minimum(ends, f(0.5 * (x0 + x1)))
    t = np.linspace(0.0, 1.0, 257)[:, None, None, None]
    p = a + t * (b - a)
    depth = np.minimum(p - lo, hi - p).min(axis=-1).max(axis=0)
    return distance, depth


def test_a_leg_meets_a_part_box_where_its_distance_to_the_box_is_zero():
    """``_leg_meets_boxes`` (what decides which rays the bodies may change) against the distance
    of segment and box: random segments, most flat along an axis, and a row of three boxes each
    (box 0 around them, tested first); cases within 1e-4 m of touching are left out."""
    rng = np.random.default_rng(3)
    n, parts = 3000, 3
    a = rng.uniform(-1.5, 1.5, (n, 3))
    b = a + rng.normal(0.0, 1.0, (n, 3))
    flat = rng.integers(0, 4, n)  # 3: no flat axis
    for k in range(3):
        b[flat == k, k] = a[flat == k, k]
    u = rng.uniform(0.0, 1.0, (n, parts, 1))  # boxes near a point of the segment
    centre = a[:, None] + u * (b - a)[:, None] + rng.normal(0.0, 0.4, (n, parts, 3))
    half = rng.uniform(0.02, 0.3, (n, parts, 3))
    lo = np.concatenate([(centre - half).min(axis=1, keepdims=True), centre - half], axis=1)
    hi = np.concatenate([(centre + half).max(axis=1, keepdims=True), centre + half], axis=1)
    a, b, lo, hi = (x.astype(np.float32) for x in (a, b, lo, hi))
    f64 = [x.astype(np.float64) for x in (a[:, None], b[:, None], lo[:, 1:], hi[:, 1:])]
    distance, depth = _segment_box_distance(*f64)
    distance, depth = distance.min(axis=1), depth.max(axis=1)
    clear = (distance > 1e-4) | (depth > 1e-4)
    dev = check_device("cpu")
    out = wp.zeros(n, dtype=wp.int32, device=dev)
    args = [wp.array(x, dtype=wp.vec3, device=dev) for x in (a, b, lo, hi)]
    wp.launch(_legs_meet, dim=n, inputs=args, outputs=[out], device=dev)
    meets = out.numpy() == 1
    assert clear.mean() > 0.95 and 0.2 < meets[clear].mean() < 0.8
    assert 0.2 < meets[clear & (flat < 3)].mean() < 0.8
    np.testing.assert_array_equal(meets[clear], distance[clear] < 1e-4)
