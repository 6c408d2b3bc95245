"""Warp kernels: rays from the transmitter against the room and body meshes, and IF synthesis.

Scattering model (one bounce). A ray of solid angle dOmega [sr] that hits a surface at range r [m] with
incidence cosine cos(theta) carries, per receive antenna, the complex voltage [sqrt(W)]

- specular (physical optics): sqrt(Pt) G(dir) |Gamma| sqrt(1 - d) dOmega / (4 pi) F
- diffuse (Lambertian, random phase): sqrt(Pt lambda^2 / (4 pi)^3) G(dir) |Gamma| sqrt(d cos(theta) dOmega) / r

where G is the one-way amplitude gain sqrt(Gt Gr) in the ray's direction and d the material's diffuse
fraction. The specular term is the physical-optics integral of cos(theta) dS over the lit surface
(dS = r^2 dOmega / cos(theta) is the ray's footprint). Each footprint is treated as a flat Gaussian-
tapered facet whose own PO integral is done analytically: across it the two-way phase varies at
2 k sin(theta) per metre, which gives F = exp(-(2 k sin(theta) l)^2 / (4 pi)) with the footprint length
l = r sqrt(dOmega) / cos(theta) along the incidence plane. Facets tile the surface, so the coherent
sum over rays is the PO integral and converges as the ray count grows (a flat plate tends to
sigma = 4 pi A^2 / lambda^2, a large sphere to pi a^2, and a small target's power falls as R^-4),
while sparse rays on oblique surfaces do not leave the sampling noise a point-sampled PO sum would.
The IF kernels sum every hit's exact per-antenna path phase.
"""

from __future__ import annotations

import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no start-up banner or per-module load lines

SPEED_OF_LIGHT = wp.constant(299792458.0)
TWO_PI = wp.constant(6.283185307179586)
NO_MESH = wp.constant(wp.uint64(0))


@wp.func
def _diffuse_phase(face: int, u: float, v: float, salt: int) -> float:
    """A random phase [rad] fixed to a spot on a face (about 1/16 of the face across)."""
    key = face * 289 + int(u * 16.0) * 17 + int(v * 16.0)
    state = wp.rand_init(salt, key)
    return TWO_PI * wp.randf(state)


@wp.kernel
def trace_one_bounce(
    room: wp.uint64,
    room_material: wp.array(dtype=wp.int32),
    body: wp.uint64,
    body_material: wp.array(dtype=wp.int32),
    body_reflectivity: wp.array(dtype=float),
    origin: wp.vec3,
    directions: wp.array(dtype=wp.vec3),
    ray_weight: wp.array(dtype=float),
    ray_solid_angle: wp.array(dtype=float),
    reflection: wp.array(dtype=float),
    diffuse: wp.array(dtype=float),
    specular_scale: float,
    diffuse_scale: float,
    wavenumber: float,
    max_distance: float,
    frame: int,
    salt: int,
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
):
    """Per ray: the first hit in the room or on a body, and its complex amplitude (0 on a miss).

    ``body_reflectivity`` scales the body's reflection amplitude per face. ``ray_weight`` is G(dir)
    per ray; ``specular_scale`` = sqrt(Pt) / (4 pi);
    ``diffuse_scale`` = sqrt(Pt lambda^2 / (4 pi)^3); ``wavenumber`` k = 2 pi / lambda [rad/m].
    Outputs are written at row ``frame``.
    """
    r = wp.tid()
    d = directions[r]
    best_t = max_distance
    found = int(0)
    material = int(0)
    reflect_factor = float(1.0)
    face = int(0)
    u = float(0.0)
    v = float(0.0)
    normal = wp.vec3(0.0, 0.0, 1.0)
    q = wp.mesh_query_ray(room, origin, d, best_t)
    if q.result:
        best_t = q.t
        found = 1
        material = room_material[q.face]
        face = q.face
        u = q.u
        v = q.v
        normal = q.normal
    if body != NO_MESH:
        qb = wp.mesh_query_ray(body, origin, d, best_t)
        if qb.result:
            best_t = qb.t
            found = 1
            material = body_material[qb.face]
            reflect_factor = body_reflectivity[qb.face]
            face = qb.face + 1000003
            u = qb.u
            v = qb.v
            normal = qb.normal
    if found == 0:
        hit_point[frame, r] = origin
        hit_amplitude[frame, r] = wp.vec2(0.0, 0.0)
        return
    cos_i = wp.abs(wp.dot(d, wp.normalize(normal)))
    gamma = reflection[material] * reflect_factor
    frac = diffuse[material]
    w = ray_weight[r]
    omega = ray_solid_angle[r]
    cos_c = wp.max(cos_i, 1.0e-3)
    sin_i = wp.sqrt(wp.max(1.0 - cos_i * cos_i, 0.0))
    footprint = best_t * wp.sqrt(omega) / cos_c
    x = 2.0 * wavenumber * sin_i * footprint
    taper = wp.exp(-x * x / (2.0 * TWO_PI))
    spec = specular_scale * w * gamma * wp.sqrt(1.0 - frac) * omega * taper
    diff = diffuse_scale * w * gamma * wp.sqrt(frac * cos_i * omega) / best_t
    phase = _diffuse_phase(face, u, v, salt)
    hit_point[frame, r] = origin + d * best_t
    hit_amplitude[frame, r] = wp.vec2(spec + diff * wp.cos(phase), diff * wp.sin(phase))


@wp.func
def _path_delay(p: wp.vec3, tx: wp.vec3, rx: wp.vec3) -> float:
    """Round-trip delay [s] transmitter -> p -> receiver."""
    return (wp.length(p - tx) + wp.length(p - rx)) / SPEED_OF_LIGHT


@wp.func
def _cycles_to_phase(cycles: float) -> float:
    """Phase [rad] in [0, 2 pi) of a (large) number of cycles, keeping float32 precision."""
    return TWO_PI * (cycles - wp.floor(cycles))


@wp.func
def _cmul(a: wp.vec2, b: wp.vec2) -> wp.vec2:
    return wp.vec2(a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


@wp.kernel
def synthesize_if(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
    num_rays: int,
    tx: wp.vec3,
    rx: wp.array(dtype=wp.vec3),
    start_frequency: float,
    slope: float,
    sample_period: float,
    out: wp.array3d(dtype=wp.vec2),
):
    """IF sample [frame, antenna, sample]: sum over hits of a exp(j 2 pi (f0 tau + S tau t - S tau^2/2)).

    One thread per output sample, summing hits in ray order: deterministic; suits GPUs.
    """
    f, a, n = wp.tid()
    t = float(n) * sample_period
    rx_a = rx[a]
    acc = wp.vec2(0.0, 0.0)
    for r in range(num_rays):
        c = hit_amplitude[f, r]
        if c[0] == 0.0 and c[1] == 0.0:
            continue
        tau = _path_delay(hit_point[f, r], tx, rx_a)
        phase = _cycles_to_phase(start_frequency * tau + slope * tau * (t - 0.5 * tau))
        acc += _cmul(c, wp.vec2(wp.cos(phase), wp.sin(phase)))
    out[f, a, n] = acc


@wp.kernel
def synthesize_if_by_antenna(
    hit_point: wp.array2d(dtype=wp.vec3),
    hit_amplitude: wp.array2d(dtype=wp.vec2),
    num_rays: int,
    num_samples: int,
    tx: wp.vec3,
    rx: wp.array(dtype=wp.vec3),
    start_frequency: float,
    slope: float,
    sample_period: float,
    out: wp.array3d(dtype=wp.vec2),
):
    """The same sum as :func:`synthesize_if`, one thread per (frame, antenna); suits CPUs.

    Per hit, the phase at sample 0 and the per-sample rotation exp(j 2 pi S tau / fs) are computed once
    and the samples follow by complex multiplication. ``out`` must be zeroed before the launch.
    """
    f, a = wp.tid()
    rx_a = rx[a]
    for r in range(num_rays):
        c = hit_amplitude[f, r]
        if c[0] == 0.0 and c[1] == 0.0:
            continue
        tau = _path_delay(hit_point[f, r], tx, rx_a)
        phase = _cycles_to_phase(start_frequency * tau - 0.5 * slope * tau * tau)
        step = _cycles_to_phase(slope * tau * sample_period)
        v = _cmul(c, wp.vec2(wp.cos(phase), wp.sin(phase)))
        rot = wp.vec2(wp.cos(step), wp.sin(step))
        for n in range(num_samples):
            out[f, a, n] = out[f, a, n] + v
            v = _cmul(v, rot)
