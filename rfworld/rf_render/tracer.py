"""Warp kernels: ray paths from the transmitter through the room and the bodies, and IF synthesis.

Paths. Each primary ray of solid angle dOmega [sr] is followed through up to K scattering vertices.
At a vertex the ray either reflects specularly (amplitude |Gamma| sqrt(1 - d)) or is transmitted into
the solid it hit: across the entry face (sqrt(1 - |Gamma|^2)), through the material
(exp(-alpha L) over the length L to the exit face) and across the exit face, then on in the same
direction. Every later vertex is connected back to the receiver by a visibility ray, attenuated the
same way by every solid it crosses (metal and bodies stop it); the first vertex needs none, since by
reciprocity its way back is the way its ray came, with the same loss. A path whose losses together
fall below MIN_AMPLITUDE (-80 dB) is followed no further. Each ray's paths are the
sequences of choices ``code`` (bit j: reflect 0 or transmit 1 at vertex j); a vertex is recorded by
the sequence whose later bits are all 0, so every distinct path prefix is counted once. One thread
per ray finds the first vertex, which every sequence shares, and follows the sequences in turn,
querying the BVH wherever a step needs it (Warp inlines each query site, the visibility loop's
unrolled). On an H200 this tracer rendered 18-22 % more frames per second than a state machine
with one query site, in one pass or in two (``benchmarks/RESULTS.md``), with bitwise
the same heatmaps.

Scattering toward the receiver at a vertex, distance s along the path from the transmitter (the
ray's unfolded length) and r_o to the receiver, incidence cosine cos(theta_i), scattering cosine
cos(theta_o), with the chain factor A of the earlier reflections and transmissions:

- specular (physical optics): sqrt(Pt) G |Gamma| sqrt(1 - d) dOmega s / (4 pi r_o) F A
- diffuse (Lambertian, random phase): sqrt(Pt lambda^2 / (4 pi)^3) G |Gamma| sqrt(d cos(theta_o)
  dOmega) / r_o A, times a random unit-power field fixed to the surface with a correlation area
  dOmega_spot, so the rays landing in one spot add coherently (each carries dOmega /
  sqrt(dOmega_spot) instead of sqrt(dOmega)) and a face's diffuse power is its Lambertian share:
  on a face of more than one spot (about lambda / 2 across, at most 16 per face edge) a lattice
  field within the face (:func:`diffuse_phasor`); on smaller faces, such as a body's, a field
  interpolated from random phasors at the mesh's vertices, shared with the neighbouring faces
  (:func:`vertex_phasor`, correlation area 4.18 faces). Both are continuous, so a hit moved by a
  rounding error, as the CPU and CUDA backends round, changes the return by as little

where G = sqrt(Gt(departure) Gr(arrival)) is the amplitude gain and d the material's diffuse
fraction. The specular term is the physical-optics integral of cos(theta_i) dS over the lit surface,
with the ray's footprint dS = s^2 dOmega / cos(theta_i), and F the integral's share of the ray's
cell. The primary rays are jittered, one per cell of an azimuth x elevation grid; each cell's
footprint on the face its ray hit is a parallelogram (the face flat, the path unfolded through
earlier reflections), across which the phase varies at k q_t per metre, q_t the tangential part of
(incident direction - scattered direction). The vertex is moved to the footprint's centre with
F = sinc(phi_az / 2) sinc(phi_el / 2), phi_* the phase change across the cell (:func:`cell_sample`):
the exact integral whatever the jitter, so only cells on an edge or a silhouette carry sampling
noise. Where the phase turns by 2 pi per cell somewhere in the sweep, a lattice of centres would
add up in grating lobes; there the vertex stays at the jittered hit with the Gaussian facet taper
F = exp(-(k |q_t| l)^2 / (4 pi)), l = s sqrt(dOmega) / cos(theta_i), blended in from pi / 2.
Monostatically (s = r_o, |q_t| = 2 sin(theta_i)) this is the backscatter of a facet; facets tile the
surface, so the coherent sum over rays is the PO integral and converges as the ray count grows
(a flat plate tends to sigma = 4 pi A^2 / lambda^2, a large sphere to pi a^2, and a small target's
power falls as R^-4). Meshes are closed solids with outward faces, so a hit whose face normal points
along the ray is an exit face. The IF kernels sum every recorded vertex's exact per-antenna delay,
(s + |p - rx_a|) / c.

Reuse. The room is static: a ray whose every query misses a frame's bodies finds what it finds in
the room without them, bit for bit. :func:`trace_paths` can record where each ray's queries went
(its legs: straight runs from a vertex, through any solids, to the next vertex or as far as the
query reached, and the visibility rays); :func:`flag_rays` marks, per ray of a frame, the choice
sequences one of whose legs meets a box around a part of a body (all of them where the first leg
does, since they share it), and :func:`bin_listed` swaps those sequences' paths without bodies,
already in the room's delay bins, for their paths traced again with the bodies. A ray over the
bodies' boxes is listed only where its primary leg meets a part's box, and the listed rays are
sorted by kind (:func:`item_kinds`), so the threads of a warp follow the same sequences. The
renderer traces them in two steps (a wavefront): :func:`trace_first` takes each ray to its first
vertex (:func:`start_path`), :func:`trace_sequences` follows each of its choice sequences in a
thread of its own (:func:`follow_sequence`), as :func:`trace_paths` does them one after another.
"""

from __future__ import annotations

import contextlib

import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no start-up banner or per-module load lines
# Forward only: no adjoint kernels are generated, which roughly halves the compile time on a fresh
# machine (the renderer never differentiates). One thread per item, without Warp's grid-stride loop
# around each kernel's body: on an H100 `trace_paths` spills 160 B instead of 288 B at the same 255
# registers and traces in 1.03 instead of 1.37 ms per frame, and `flag_rays` takes 0.065 instead of
# 0.085 ms (benchmarks/RESULTS.md). The CPU backend ignores the option.
wp.set_module_options({"enable_backward": False, "default_grid_stride": False})

PI = wp.constant(3.141592653589793)
TWO_PI = wp.constant(6.283185307179586)
# The IF kernels measure delays and carrier phases in float64 from the float32 path records, so
# both backends round the same way (thousands of carrier cycles kept to a micro-radian).
# [s/m] 1 / c: a delay is a length times it (a float64 division costs a card several times a
# multiplication's float64 instructions, and the delay bins run at the card's float64 rate).
SECONDS_PER_METRE_F64 = wp.constant(wp.float64(1.0 / 299792458.0))
TWO_PI_F64 = wp.constant(wp.float64(6.283185307179586))
HALF_F64 = wp.constant(wp.float64(0.5))
NO_MESH = wp.constant(wp.uint64(0))
EPS = wp.constant(1.0e-4)  # offset [m] of a ray restarted at a surface
MAX_CROSSINGS = wp.constant(8)  # surfaces a visibility ray may pass through
# A path is not followed once the product of its losses [1] (its chain, times its visibility ray's
# on the way back) falls below this: 80 dB under its ray's own first return, past what a heatmap
# shows. On the benchmark scene (rfpose, 512 x 384 + 128 x 128 rays, 16 frames) 1e-4 against 1e-6
# changes the heatmaps by 5e-7 to 1.7e-6 relative L2 (at most 6e-4 dB within 40 dB of a frame's
# peak) and saves 18 % of the queries, mostly of rays into a body's limbs.
MIN_AMPLITUDE = wp.constant(1.0e-4)
BODY_FACE = wp.constant(1000003)  # Hit.face of body face f: BODY_FACE + f (room faces below)
MAX_BODY_BOXES = wp.constant(4)  # boxes of bodies per row, for the rays over the bodies
# Phasors a diffuse field interpolates: a face's vertices, a lattice cell's corners (in this order,
# Scene.field_corners).
VERTEX_CORNERS = wp.constant(3)
LATTICE_CORNERS = wp.constant(4)
FIELD_CORNERS = (VERTEX_CORNERS, LATTICE_CORNERS)

# Every mesh's BVH (built once per mesh, refitted per frame): top-down surface-area-heuristic
# splits ("sah", built on the host) on every device. None is Warp's choice per device, "sah" on the
# CPU and a bottom-up LBVH ("lbvh", built on the card) on CUDA. On an H200 SAH trees traced 10-12 %
# faster (``benchmarks/gpu/render_ab.sh`` with VARIANTS="new=. sah=.@sah"); their
# build costs milliseconds of host time per mesh, paid once per renderer and launch row since the
# renderer keeps its body meshes between calls. One triangle per leaf (Warp's default for SAH is 4):
# the ray-triangle test costs more than a box test, so on an H100 the trace took 0.652 instead of
# 0.748 ms per frame at the render benchmark's budget (2 per leaf 0.678, 8 per leaf 0.917), and
# the floor 0.105 instead of 0.109 ms.
BVH_CONSTRUCTOR = "sah"
BVH_LEAF_SIZE = 1  # None: Warp's default for the constructor


@wp.struct
class Hit:
    found: int
    t: float
    face: int
    u: float
    v: float
    normal: wp.vec3
    material: int
    factor: float
    area: float


@wp.struct
class Materials:
    """Per material id: |Gamma|, interface transmission, attenuation [1/m], diffuse fraction."""

    reflection: wp.array(dtype=float)
    transmission: wp.array(dtype=float)
    attenuation: wp.array(dtype=float)
    diffuse: wp.array(dtype=float)


@wp.struct
class Scene:
    """The static rooms and, per row of a launch (a frame or a chirp), its room and bodies' mesh.

    Face tables of all rooms (and of all body meshes) are concatenated; a row's faces start at its
    offset."""

    rooms: wp.array(dtype=wp.uint64)  # [rooms] mesh ids
    room_face_offset: wp.array(dtype=wp.int32)  # [rooms]
    room_material: wp.array(dtype=wp.int32)  # [faces of all rooms]
    room_area: wp.array(dtype=float)  # [faces of all rooms] [m^2]
    row_room: wp.array(dtype=wp.int32)  # [rows]
    bodies: wp.array(dtype=wp.uint64)  # [rows] body mesh ids (NO_MESH: no body)
    body_face_offset: wp.array(dtype=wp.int32)  # [rows]
    body_material: wp.array(dtype=wp.int32)  # [faces of all body meshes]
    body_reflectivity: wp.array(dtype=float)  # [faces of all body meshes]
    body_area: wp.array2d(dtype=float)  # [rows, faces] [m^2]
    # Loop counts read from memory: the CUDA compiler unrolled loops of two and of three or four
    # trips whose counts it could bound, and a copy of Warp's BVH traversal or of a sine per trip
    # made trace_paths' code larger, which its warps wait on instruction fetch for (Nsight Compute's
    # first stall). With one traversal in closest_hit and one sine and cosine in
    # surface_phasor its code went from 206 to 129 KB and an H100 traced a frame in 0.545 instead of
    # 0.654 ms (benchmarks/RESULTS.md).
    row_meshes: wp.array(dtype=wp.int32)  # [rows] meshes queried: 1 the room, 2 then its bodies
    field_corners: wp.array(dtype=wp.int32)  # [2] FIELD_CORNERS: 3 a face's vertices, 4 a cell's


@contextlib.contextmanager
def bvh_constructor(constructor: str | None):
    """Every mesh :func:`build_mesh` builds inside it gets its BVH from ``constructor`` (one of
    Warp's: "sah", "median", "lbvh", ...; None: Warp's default per device); the module's
    :data:`BVH_CONSTRUCTOR` is restored after."""
    global BVH_CONSTRUCTOR
    saved, BVH_CONSTRUCTOR = BVH_CONSTRUCTOR, constructor
    try:
        yield
    finally:
        BVH_CONSTRUCTOR = saved


def build_mesh(points: wp.array, indices: wp.array) -> wp.Mesh:
    """A Warp mesh over ``points`` [vertex] (vec3) and ``indices`` [3 * face] (int32) with the
    renderer's BVH (:data:`BVH_CONSTRUCTOR`), on the arrays' device."""
    return wp.Mesh(
        points=points,
        indices=indices,
        bvh_constructor=BVH_CONSTRUCTOR,
        bvh_leaf_size=BVH_LEAF_SIZE,
    )


@wp.kernel
def face_areas(
    points: wp.array2d(dtype=wp.vec3),
    indices: wp.array(dtype=wp.int32),
    area: wp.array2d(dtype=float),
):
    """Area [m^2] of each triangle [row, face] of meshes sharing ``indices``, points [row, vertex]."""
    row, f = wp.tid()
    a = points[row, indices[3 * f]]
    b = points[row, indices[3 * f + 1]]
    c = points[row, indices[3 * f + 2]]
    area[row, f] = 0.5 * wp.length(wp.cross(b - a, c - a))


@wp.func
def closest_hit(scene: Scene, row: int, start: wp.vec3, d: wp.vec3, max_t: float) -> Hit:
    """The nearest hit in the room or on row ``row``'s bodies along ``d`` within ``max_t``."""
    h = Hit()
    h.found = 0
    h.t = max_t
    h.factor = 1.0
    room = scene.row_room[row]
    mesh = scene.rooms[room]
    meshes = scene.row_meshes[row]
    on_body = int(0)
    # The room, then the bodies up to the room's hit: one traversal in the code (Scene).
    while on_body < meshes:
        q = wp.mesh_query_ray(mesh, start, d, h.t)
        if q.result:
            h.found = 1
            h.t = q.t
            h.u = q.u
            h.v = q.v
            h.normal = wp.normalize(q.normal)
            if on_body == 0:
                h.face = q.face
                h.material = scene.room_material[scene.room_face_offset[room] + q.face]
                h.area = scene.room_area[scene.room_face_offset[room] + q.face]
            else:
                h.face = q.face + BODY_FACE
                h.material = scene.body_material[scene.body_face_offset[row] + q.face]
                h.factor = scene.body_reflectivity[scene.body_face_offset[row] + q.face]
                h.area = scene.body_area[row, q.face]
        on_body += 1
        mesh = scene.bodies[row]
    return h


@wp.func
def visibility(
    scene: Scene,
    row: int,
    mats: Materials,
    start: wp.vec3,
    d: wp.vec3,
    distance: float,
    floor: float,
):
    """Amplitude factor [1] of the way from ``start`` along ``d`` over ``distance`` [m]: the
    product of every crossed face's transmission and of the absorption inside crossed solids (0
    once it falls below ``floor``); and the closest-hit queries it took."""
    amp = float(1.0)
    pos = start
    left = distance
    inside = float(0.0)  # distance travelled since the last entry face
    made = int(0)
    # A while loop, not ``for _ in range(MAX_CROSSINGS)``: Warp unrolls a constant range, which
    # inlined eight copies of the two BVH traversals here and doubled trace_paths' code.
    while made < MAX_CROSSINGS:
        h = closest_hit(scene, row, pos, d, left)
        made += 1
        if h.found == 0:
            return amp, made
        m = h.material
        inside += h.t
        if wp.dot(d, h.normal) < 0.0:
            amp *= mats.transmission[m]
            inside = 0.0
        else:
            amp *= mats.transmission[m] * wp.exp(-mats.attenuation[m] * inside)
        if amp < floor:
            return 0.0, made
        pos = pos + d * (h.t + EPS)
        left -= h.t + EPS
    return 0.0, made


@wp.func
def amplitude_gain(d: wp.vec3, boresight: wp.vec3, gain0: float, exponent: float) -> float:
    """One-way amplitude gain sqrt(G0 cos^q) of an antenna toward ``d`` (0 behind it)."""
    c = wp.max(wp.dot(d, boresight), 0.0)
    return wp.sqrt(gain0 * wp.pow(c, exponent))


SPOTS = wp.constant(16)  # most diffuse spots per face edge (SPOTS^2 / 2 spots per face)


@wp.func
def spots_per_edge(area: float, spot_side: float) -> int:
    """Diffuse spots along a face's edge: the face's size over ``spot_side`` [m], 1 to SPOTS."""
    return wp.clamp(int(wp.sqrt(2.0 * area) / spot_side), 1, SPOTS)


# The diffuse field's lattice is this much finer than its spots: bilinear interpolation between
# independent unit phasors, normalised to unit power, has a correlation area (the integral of its
# correlation function) of 4 asinh(1)^4 = 2.414 lattice cells, so with the lattice 2 asinh(1)^2 =
# 1.554 times finer than the spots the field keeps one spot's correlation area.
LATTICE_PER_SPOT = wp.constant(1.553638799791392)


@wp.func
def surface_phasor(
    mesh: wp.uint64,
    face: int,
    lattice_face: int,
    key: int,
    u: float,
    v: float,
    spots: int,
    salt: int,
    corners: int,
) -> wp.vec2:
    """The diffuse field's unit-power phasor at barycentric (``u``, ``v``) of ``face`` of
    ``mesh``: :func:`diffuse_phasor`'s (its lattice keyed by ``lattice_face``) where ``spots`` >=
    2, else :func:`vertex_phasor`'s (its vertices keyed ``key`` + vertex index). One loop over the
    ``corners`` phasors (the lattice cell's 4 or the face's 3 vertices, FIELD_CORNERS) draws them,
    so trace_paths' code holds one sine and one cosine for both fields instead of seven of each."""
    lattice = spots >= 2
    n = float(spots) * LATTICE_PER_SPOT
    fu = wp.clamp(u, 0.0, 1.0) * n
    fv = wp.clamp(v, 0.0, 1.0) * n
    i = int(wp.floor(fu))
    j = int(wp.floor(fv))
    tu = fu - float(i)
    tv = fv - float(j)
    wu0 = 1.0 - tu
    wv0 = 1.0 - tv
    w0 = wp.max(u, 0.0)
    w1 = wp.max(v, 0.0)
    w2 = wp.max(1.0 - u - v, 0.0)
    z = wp.vec2(0.0, 0.0)
    c = int(0)
    while c < corners:
        seed = salt + 7919
        w = w0
        if lattice:
            # Corners (i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1) in turn.
            seed = salt
            di = c & 1
            dj = c >> 1
            offset = lattice_face * 1024 + (i + di) * 32 + j + dj
            w = wp.where(di == 1, tu, wu0) * wp.where(dj == 1, tv, wv0)
        else:
            offset = key + wp.mesh_get_index(mesh, 3 * face + c)
            if c == 1:
                w = w1
            elif c == 2:
                w = w2
        state = wp.rand_init(seed, offset)
        phase = TWO_PI * wp.randf(state)
        z += wp.vec2(wp.cos(phase), wp.sin(phase)) * w
        c += 1
    if lattice:
        return z / wp.sqrt((wu0 * wu0 + tu * tu) * (wv0 * wv0 + tv * tv))
    return z / wp.sqrt(wp.max(w0 * w0 + w1 * w1 + w2 * w2, 1.0e-12))


@wp.func
def diffuse_phasor(face: int, u: float, v: float, spots: int, salt: int) -> wp.vec2:
    """The diffuse field's unit-power phasor at barycentric (``u``, ``v``) of a face with
    ``spots`` >= 2 spots per edge: the bilinear interpolation of random phasors on a lattice
    LATTICE_PER_SPOT times finer, divided by the root of the weights' squares. The field is
    continuous across the face (a hit moved by a rounding error changes it by as little), with
    unit mean power and one spot's correlation area."""
    return surface_phasor(NO_MESH, 0, face, 0, u, v, spots, salt, LATTICE_CORNERS)


# Faces of one spot or less carry a field interpolated between random phasors at their vertices
# (shared with the neighbouring faces, so continuous across edges). With the weights normalised
# as above its correlation area is 2 E[1 / sqrt(sum of squared barycentrics)]^2 = 4.18 faces on a
# mesh of equal faces (a closed or planar mesh has half as many vertices as faces).
VERTEX_FIELD_FACES = wp.constant(4.180237)
BODY_VERTEX_KEY = wp.constant(1 << 28)  # body vertex i's phasor key: BODY_VERTEX_KEY + i


@wp.func
def vertex_phasor(mesh: wp.uint64, face: int, u: float, v: float, key: int, salt: int) -> wp.vec2:
    """The diffuse field's unit-power phasor at barycentric (``u``, ``v``) of ``face`` of
    ``mesh``: its vertices' random phasors (keyed ``key`` + vertex index) weighted by (u, v,
    1 - u - v), divided by the root of the weights' squares."""
    return surface_phasor(mesh, face, 0, key, u, v, 1, salt, VERTEX_CORNERS)


@wp.struct
class Vertex:
    """Where a path meets its next scattering surface (``found`` 0: it leaves the scene)."""

    found: int
    hit: Hit
    point: wp.vec3
    chain: float
    travelled: float
    steps: int


@wp.func
def next_vertex(
    scene: Scene,
    row: int,
    mats: Materials,
    pos: wp.vec3,
    d: wp.vec3,
    chain: float,
    travelled: float,
    max_distance: float,
    steps: int,
    max_steps: int,
) -> Vertex:
    """Follows the ray from ``pos`` along ``d`` to the next face it enters, passing through the
    exit faces of a solid it starts in (a radar inside a wall) with that solid's loss; ``chain``
    [1] and ``travelled`` [m] carry on from the path so far; at most ``max_steps`` queries in all."""
    out = Vertex()
    out.found = 0
    while steps < max_steps:
        steps += 1
        h = closest_hit(scene, row, pos, d, max_distance - travelled)
        if h.found == 0:
            break
        m = h.material
        p = pos + d * h.t
        travelled += h.t
        if wp.dot(d, h.normal) > 0.0:
            chain *= mats.transmission[m] * wp.exp(-mats.attenuation[m] * h.t)
            if chain < MIN_AMPLITUDE:
                break  # nothing left to follow
            pos = p + d * EPS
            continue
        out.found = 1
        out.hit = h
        out.point = p
        out.chain = chain
        out.travelled = travelled
        break
    out.steps = steps
    return out


# Phase change per cell [rad] at the sweep's top frequency where a cell sample starts to blend
# from its centre into its jittered point, and where it is the jittered point alone.
RAMP_START = wp.constant(0.5 * 3.141592653589793)
RAMP_END = wp.constant(2.0 * 3.141592653589793)


@wp.func
def _sinc(x: float) -> float:
    """sin(x) / x, 1 at 0."""
    if wp.abs(x) < 1.0e-4:
        return 1.0
    return wp.sin(x) / x


@wp.struct
class CellSample:
    """A ray's specular sample of its cell: a real weight [1] and the shift [m] of its vertex."""

    weight: float
    shift: wp.vec3


@wp.func
def cell_sample(
    kq: wp.vec3,
    n: wp.vec3,
    d: wp.vec3,
    cos_i: float,
    distance: float,
    step_az: wp.vec3,
    step_el: wp.vec3,
    to_centre: wp.vec2,
    band_top: float,
    max_extent: float,
    taper: float,
) -> CellSample:
    """The cell integral of a ray's specular term: its cell's footprint on the flat face it hit, as
    one point at the footprint's centre with weight mean(exp(j k q . (x - centre))).

    With the face's plane and the path length linear across the cell, the footprint is the
    parallelogram spanned by the hit point's shifts for the cell's two direction steps (a shift
    ``delta_d`` of the direction moves the hit point by distance (delta_d - d (n . delta_d) /
    (n . d)) within the face); the phase changes by ``kq`` [rad/m] per metre along it, by phi_az
    and phi_el across the cell, so the weight is sinc(phi_az / 2) sinc(phi_el / 2). The vertex
    moves to the centre, ``to_centre`` [cells] away: a ray in a cell that lies on one face then
    gives the cell's integral whatever its jitter (the jitter still decides which face a cell on an
    edge or a silhouette is given to, by the share each covers). A lattice of points represents the
    integral only while the phase changes by less than 2 pi per cell at every frequency of the
    sweep (``band_top`` = top / centre frequency); from RAMP_START to RAMP_END the sample blends
    into the jittered point with the Gaussian ``taper`` (a random place breaks up the lattice's
    grating lobes). So it does where a footprint edge grows from half of ``max_extent`` [m] to all
    of it (a grazing footprint, where the face's plane and the linear path no longer hold)."""
    out = CellSample()
    out.weight = taper
    out.shift = wp.vec3(0.0, 0.0, 0.0)
    shift_az = (step_az + d * (wp.dot(n, step_az) / cos_i)) * distance
    shift_el = (step_el + d * (wp.dot(n, step_el) / cos_i)) * distance
    phi_az = wp.dot(kq, shift_az)
    phi_el = wp.dot(kq, shift_el)
    top = wp.max(wp.abs(phi_az), wp.abs(phi_el)) * band_top
    extent = wp.max(wp.length(shift_az), wp.length(shift_el)) / max_extent
    if top >= RAMP_END or extent >= 1.0:
        return out
    c = float(1.0)
    if top > RAMP_START:
        c = 0.5 + 0.5 * wp.cos(PI * (top - RAMP_START) / (RAMP_END - RAMP_START))
    if extent > 0.5:
        c *= 0.5 + 0.5 * wp.cos(PI * (extent - 0.5) / 0.5)
    w = _sinc(0.5 * phi_az) * _sinc(0.5 * phi_el)
    out.weight = w * c + taper * (1.0 - c)
    out.shift = (shift_az * to_centre[0] + shift_el * to_centre[1]) * c
    return out


# The math libraries of Warp's CPU and CUDA backends round float32 sin, cos, atan2 and asin
# differently in the last bit, and a ray direction one ulp off can land on another face (or the
# other side of a box edge). Where a ray's geometry needs them, they go through float64, which
# both round to the same float32 (the float64 results agree to far better than a float32 ulp).
@wp.func
def _sin(x: float) -> float:
    return wp.float32(wp.sin(wp.float64(x)))


@wp.func
def _cos(x: float) -> float:
    return wp.float32(wp.cos(wp.float64(x)))


@wp.func
def _atan2(y: float, x: float) -> float:
    return wp.float32(wp.atan2(wp.float64(y), wp.float64(x)))


@wp.func
def _asin(x: float) -> float:
    return wp.float32(wp.asin(wp.float64(x)))


@wp.struct
class Segment:
    """A segment from ``a`` [m] as its slab test takes it: per axis 1 / (b - a) [1/m] (``inv``),
    0 where the segment is flat along that axis (``flat`` 1: under 1e-9 m)."""

    a: wp.vec3
    inv: wp.vec3
    flat: wp.vec3i


@wp.func
def _segment(a: wp.vec3, b: wp.vec3) -> Segment:
    """The segment from ``a`` to ``b`` [m], its three divisions done once for every box."""
    out = Segment()
    out.a = a
    d = b - a
    for k in range(3):
        if wp.abs(d[k]) < 1.0e-9:
            out.flat[k] = 1
        else:
            out.inv[k] = 1.0 / d[k]
    return out


@wp.func
def _segment_meets_box(s: Segment, lo: wp.vec3, hi: wp.vec3) -> bool:
    """Whether segment ``s`` meets the axis-aligned box [``lo``, ``hi``] [m]."""
    t0 = float(0.0)
    t1 = float(1.0)
    for k in range(3):
        if s.flat[k] == 1:
            if s.a[k] < lo[k] or s.a[k] > hi[k]:
                return False
        else:
            ta = (lo[k] - s.a[k]) * s.inv[k]
            tb = (hi[k] - s.a[k]) * s.inv[k]
            t0 = wp.max(t0, wp.min(ta, tb))
            t1 = wp.min(t1, wp.max(ta, tb))
    return t0 <= t1


@wp.func
def _leg_meets_boxes(
    a: wp.vec3,
    b: wp.vec3,
    box_lo: wp.array2d(dtype=wp.vec3),
    box_hi: wp.array2d(dtype=wp.vec3),
    row: int,
    boxes: int,
) -> bool:
    """Whether the segment from ``a`` to ``b`` meets one of boxes 1 to ``boxes`` - 1 of ``row``
    (box 0 holds them all and is tested first)."""
    s = _segment(a, b)
    if not _segment_meets_box(s, box_lo[row, 0], box_hi[row, 0]):
        return False
    for k in range(1, boxes):
        if _segment_meets_box(s, box_lo[row, k], box_hi[row, k]):
            return True
    return False


@wp.struct
class BodyRay:
    """A ray over a box of bodies (``found`` 0: one the row's boxes leave unused)."""

    found: int
    direction: wp.vec3  # world frame
    solid_angle: float  # [sr]
    to_centre: wp.vec2  # from the ray to its cell's centre [cells]
    cell_azimuth: float  # [rad]
    cell_elevation: float  # [rad]


@wp.func
def body_ray(
    body_box: wp.array2d(dtype=wp.vec4),
    body_grid: wp.array2d(dtype=wp.vec3i),
    body_jitter: wp.array(dtype=wp.vec2),
    rotation: wp.mat33,
    row: int,
    k: int,
) -> BodyRay:
    """Ray ``k`` over row ``row``'s boxes of bodies (as :func:`trace_paths` lays them out), the
    radar's axes the columns of ``rotation``."""
    out = BodyRay()
    out.found = 0
    # The box first, then its ray: the trigonometry once in the code, not in each unrolled box.
    chosen = int(-1)
    local = int(0)
    for b in range(MAX_BODY_BOXES):
        grid = body_grid[row, b]
        mine = k - grid[2]
        if chosen < 0 and mine >= 0 and mine < grid[0] * grid[1]:
            chosen = b
            local = mine
    if chosen < 0:
        return out
    out.found = 1
    grid = body_grid[row, chosen]
    box = body_box[row, chosen]
    ia = local // grid[1]
    ie = local - ia * grid[1]
    da = (box[2] - box[0]) / float(grid[0])
    de = (box[3] - box[1]) / float(grid[1])
    jitter = body_jitter[k]
    az = box[0] + (float(ia) + jitter[0]) * da
    low = box[1] + float(ie) * de
    el = low + jitter[1] * de
    out.direction = rotation * wp.vec3(_cos(el) * _sin(az), _cos(el) * _cos(az), _sin(el))
    out.solid_angle = da * (_sin(low + de) - _sin(low))
    out.to_centre = wp.vec2(0.5 - jitter[0], 0.5 - jitter[1])
    out.cell_azimuth = da
    out.cell_elevation = de
    return out


@wp.func
def _meets_parts(
    origin: wp.vec3,
    d: wp.vec3,
    max_distance: float,
    part_count: wp.array(dtype=wp.int32),
    part_lo: wp.array2d(dtype=wp.vec3),
    part_hi: wp.array2d(dtype=wp.vec3),
    row: int,
) -> bool:
    """Whether the ray from ``origin`` along ``d`` within ``max_distance`` [m] meets one of row
    ``row``'s boxes around the bodies' parts (``part_count`` 0: no test, True)."""
    boxes = part_count[row]
    if boxes == 0:
        return True
    return _leg_meets_boxes(origin, origin + d * max_distance, part_lo, part_hi, row, boxes)


# Threads per block of :func:`trace_paths` and :func:`trace_sequences`, also their launch bounds
# (:func:`trace_first`, a query a thread, keeps Warp's 256): at most 65536 / 1024 = 64
# registers a thread, 32 warps per SM of an H100 instead of 8 at 255. Nsight Compute found the
# trace latency bound (1.2-1.6 active and 0.3 eligible warps per scheduler). Once the visibility
# loop above stopped doubling the kernel's code, blocks of 512 at 128 registers paid for the 528 B
# they spill (0.745 instead of 0.961 ms per frame on an H100 at the render benchmark's budget;
# two blocks of 256 0.776 ms, presumably as an SM then traces one run of neighbouring sorted
# rays), and once closest_hit held one BVH traversal (Scene), blocks of 1024 at 64 registers
# (784 B spilled) paid too: 0.494-0.497 instead of 0.551 ms (benchmarks/RESULTS.md). Split in
# two steps, trace_sequences spills 528 B at 64 registers in 85 KB of code, and the two
# took 0.418 ms. The CPU ignores both.
TRACE_BLOCK = 1024


@wp.struct
class Tracing:
    """What the tracer's kernels take besides the scene, the materials, the rays to trace and
    their slots: each room's radar and its rays, the rows' boxes of bodies and their parts, the
    scales and the limits (as :func:`trace_paths` documents them)."""

    origins: wp.array(dtype=wp.vec3)  # [rooms] the transmitter (also the receiver) [m], world
    boresights: wp.array(dtype=wp.vec3)  # [rooms] unit vectors, world
    radar_positions: wp.array(dtype=wp.vec3)  # [rooms] [m], world
    radar_rotations: wp.array(dtype=wp.mat33)  # [rooms] the radar frame's axes as columns
    gain0: float  # the antennas' peak power gain G0 [1]
    exponent: float  # q of the gain pattern G0 cos^q [1]
    directions: wp.array2d(dtype=wp.vec3)  # [rooms, grid rays] unit vectors, world
    ray_solid_angle: wp.array(dtype=float)  # [grid rays] [sr]
    ray_to_centre: wp.array(dtype=wp.vec2)  # [grid rays] [cells]
    cell_azimuth: float  # the grid's cell [rad]
    cell_elevation: float  # [rad]
    grid_rays: int
    body_box: wp.array2d(dtype=wp.vec4)  # [rows, MAX_BODY_BOXES] [rad], radar frame
    body_grid: wp.array2d(dtype=wp.vec3i)  # [rows, MAX_BODY_BOXES] (across az, across el, first)
    body_jitter: wp.array(dtype=wp.vec2)  # [body rays] [cells]
    part_count: wp.array(dtype=wp.int32)  # [rows] boxes around the bodies' parts, 0: no test
    part_lo: wp.array2d(dtype=wp.vec3)  # [rows, parts] [m], world
    part_hi: wp.array2d(dtype=wp.vec3)  # [rows, parts] [m], world
    band_top: float  # the sweep's top over its centre frequency [1]
    specular_scale: float  # sqrt(Pt) / (4 pi)
    diffuse_scale: float  # sqrt(Pt lambda^2 / (4 pi)^3)
    wavenumber: float  # [rad/m]
    max_distance: float  # the longest round-trip path the IF band holds [m]
    bounces: int
    row_salt: wp.array(dtype=wp.int32)  # [rows] the diffuse phases' seeds


@wp.struct
class PathSlots:
    """Where the tracer's kernels write: each path's vertices, the queries per ray and, where
    ``leg_end`` is not empty, the legs (as :func:`trace_paths` documents them)."""

    vertex_point: wp.array2d(dtype=wp.vec3)  # [rows, slots] [m], radar frame
    vertex_length: wp.array2d(dtype=float)  # [rows, slots] from the transmitter [m]
    vertex_amplitude: wp.array2d(dtype=wp.vec2)  # [rows, slots] complex, toward the receiver
    queries: wp.array2d(dtype=wp.int32)  # [rows, rays] closest-hit queries
    leg_end: wp.array2d(dtype=wp.vec3)  # [rows, rays x legs] [m], world; empty: not logged
    leg_mask: wp.array2d(dtype=wp.vec2i)  # [rows, rays] the legs queried, the visibility rays


@wp.struct
class PathHead:
    """A ray's start, shared by its choice sequences: its first vertex and what each sequence
    carries on from it (``alive`` 0: no sequence to follow)."""

    alive: int
    first: Vertex
    d0: wp.vec3  # the primary ray's direction, world frame
    step_az: wp.vec3  # its cell's edges as direction steps [1], world frame
    step_el: wp.vec3
    omega: float  # its solid angle [sr]
    to_centre: wp.vec2  # from the ray to its cell's centre [cells]
    g_tx: float  # the transmit amplitude gain along it [1]


@wp.func
def _out_slot(compact: int, frame: int, r: int, i: int):
    """Where thread i writes ray ``r`` of row ``frame``: as ray i of row 0 (``compact`` 1) or
    at its own row and ray."""
    if compact == 1:
        return 0, i
    return frame, r


@wp.func
def start_path(
    scene: Scene,
    mats: Materials,
    t: Tracing,
    frame: int,
    r: int,
    out_row: int,
    out_ray: int,
    slots: PathSlots,
) -> PathHead:
    """Ray ``r`` of row ``frame`` up to its first vertex, as :func:`trace_paths` takes them: its
    output slots zeroed, its queries so far in ``queries[frame, r]`` and, where ``leg_end`` is
    not empty, its first leg logged. Not alive where it has no first vertex, or where that vertex
    belongs to the other kind of ray (over the bodies' boxes or the field of view's grid)."""
    out = PathHead()
    out.alive = 0
    codes = 1 << (t.bounces - 1)
    log = slots.leg_end.shape[0] > 0
    legs = 1 + codes * (t.bounces - 1)
    room = scene.row_room[frame]
    origin = t.origins[room]
    boresight = t.boresights[room]
    for slot in range(out_ray * codes * t.bounces, (out_ray + 1) * codes * t.bounces):
        slots.vertex_amplitude[out_row, slot] = wp.vec2(0.0, 0.0)
        slots.vertex_point[out_row, slot] = wp.vec3(0.0, 0.0, 0.0)
        slots.vertex_length[out_row, slot] = 0.0
    rotation = t.radar_rotations[room]
    to_radar = wp.transpose(rotation)
    is_body_ray = int(0)
    d0 = wp.vec3()
    omega = float(0.0)
    to_centre = wp.vec2()
    da = t.cell_azimuth
    de = t.cell_elevation
    if r < t.grid_rays:
        d0 = t.directions[room, r]
        omega = t.ray_solid_angle[r]
        to_centre = t.ray_to_centre[r]
    else:
        ray = body_ray(t.body_box, t.body_grid, t.body_jitter, rotation, frame, r - t.grid_rays)
        if ray.found == 0:
            slots.queries[frame, r] = 0
            return out  # a ray the row's boxes leave unused
        d0 = ray.direction
        if not _meets_parts(origin, d0, t.max_distance, t.part_count, t.part_lo, t.part_hi, frame):
            slots.queries[frame, r] = 0
            return out  # it meets no part of a body, so its first vertex is not on one
        omega = ray.solid_angle
        to_centre = ray.to_centre
        da = ray.cell_azimuth
        de = ray.cell_elevation
        is_body_ray = 1
    g_tx = amplitude_gain(d0, boresight, t.gain0, t.exponent)
    # The ray's cell edges as direction steps [1] in the world frame: d(d)/d(az) d_az and
    # d(d)/d(el) d_el at the ray, from its radar-frame direction (x, y, z) = (cos el sin az,
    # cos el cos az, sin el).
    dr = to_radar * d0
    cos_el = wp.max(wp.sqrt(dr[0] * dr[0] + dr[1] * dr[1]), 1.0e-6)
    step_az = rotation * wp.vec3(dr[1], -dr[0], 0.0) * da
    step_el = rotation * wp.vec3(-dr[2] * dr[0] / cos_el, -dr[2] * dr[1] / cos_el, cos_el)
    step_el = step_el * de
    max_steps = t.bounces + 4
    first = next_vertex(scene, frame, mats, origin, d0, 1.0, 0.0, t.max_distance, 0, max_steps)
    slots.queries[frame, r] = first.steps
    if log:
        slots.leg_end[frame, r * legs] = wp.where(
            first.found == 1, first.point, origin + d0 * t.max_distance
        )
        slots.leg_mask[frame, r] = wp.vec2i(0, 0)
    if first.found == 0:
        return out
    on_body = first.hit.face >= BODY_FACE
    # The boxes' paths from the boxes' rays only, the others from the field of view's rays only
    # (a grid ray is tested against the boxes only where it starts a path on a body).
    if is_body_ray == 1:
        if not on_body:
            return out
    elif on_body:
        dr0 = to_radar * d0
        az = _atan2(dr0[0], dr0[1])
        el = _asin(wp.clamp(dr0[2], -1.0, 1.0))
        for b in range(MAX_BODY_BOXES):
            box = t.body_box[frame, b]
            if az >= box[0] and az < box[2] and el >= box[1] and el < box[3]:
                return out
    out.alive = 1
    out.first = first
    out.d0 = d0
    out.step_az = step_az
    out.step_el = step_el
    out.omega = omega
    out.to_centre = to_centre
    out.g_tx = g_tx
    return out


@wp.func
def follow_sequence(
    scene: Scene,
    mats: Materials,
    t: Tracing,
    head: PathHead,
    code: int,
    frame: int,
    r: int,
    out_row: int,
    out_ray: int,
    slots: PathSlots,
):
    """Choice sequence ``code`` of ray ``r`` of row ``frame`` from its start ``head``
    (:func:`start_path`), as :func:`trace_paths` follows it: writes its slots and, where
    ``leg_end`` is not empty, logs its legs. Returns the closest-hit queries it made after the
    first vertex's, and the bits of the legs it queried and of the vertices that cast a
    visibility ray (``leg_mask``'s)."""
    codes = 1 << (t.bounces - 1)
    log = slots.leg_end.shape[0] > 0
    legs = 1 + codes * (t.bounces - 1)
    mask_legs = int(0)
    mask_vis = int(0)
    room = scene.row_room[frame]
    origin = t.origins[room]
    boresight = t.boresights[room]
    radar_position = t.radar_positions[room]
    to_radar = wp.transpose(t.radar_rotations[room])
    salt = t.row_salt[frame]
    first = head.first
    omega = head.omega
    to_centre = head.to_centre
    g_tx = head.g_tx
    max_steps = t.bounces + 4
    made = int(0)
    base = (out_ray * codes + code) * t.bounces
    # Every sequence's first slot holds the shared first vertex (recorded, with its amplitude,
    # only by code 0): the IF kernels re-measure each path's first leg from each transmitter.
    slots.vertex_point[out_row, base] = to_radar * (first.point - radar_position)
    slots.vertex_length[out_row, base] = first.travelled
    leg = code * (t.bounces - 1) - 1  # leg j's bit: leg + j
    cur = first
    d = head.d0
    sa = head.step_az
    se = head.step_el
    j = int(0)
    while cur.found == 1:
        h = cur.hit
        p = cur.point
        chain = cur.chain
        travelled = cur.travelled
        m = h.material
        n = h.normal
        gamma = mats.reflection[m] * h.factor
        frac = mats.diffuse[m]
        cos_i = wp.max(-wp.dot(d, n), 1.0e-3)
        if (code >> j) == 0:
            to_rx = origin - p
            r_o = wp.length(to_rx)
            d_o = to_rx / r_o
            cos_o = wp.dot(d_o, n)
            # Paths longer than max_distance beat above the IF band (the anti-alias filter).
            if cos_o > 0.0 and travelled + r_o <= t.max_distance:
                # The first vertex sees the receiver back along the way its ray came (the
                # receiver sits at the origin): by reciprocity that way's loss equals the
                # chain so far, so only later vertices cast a visibility ray.
                vis = chain
                if j > 0:
                    # The path ends where chain and visibility together fall below
                    # MIN_AMPLITUDE (the chain is at least that here).
                    floor = MIN_AMPLITUDE / chain
                    vis, seen = visibility(scene, frame, mats, p + n * EPS, d_o, r_o - EPS, floor)
                    made += seen
                    mask_vis = mask_vis | (1 << (leg + j))
                if vis > 0.0:
                    g = g_tx * amplitude_gain(-d_o, boresight, t.gain0, t.exponent)
                    q = d - d_o
                    spec = t.specular_scale * g * gamma * wp.sqrt(1.0 - frac) * omega
                    spec = spec * travelled / r_o
                    qt = wp.length(q - n * wp.dot(q, n))
                    footprint = travelled * wp.sqrt(omega) / cos_i
                    x = t.wavenumber * qt * footprint
                    cell = cell_sample(
                        t.wavenumber * q,
                        n,
                        d,
                        cos_i,
                        travelled,
                        sa,
                        se,
                        to_centre,
                        t.band_top,
                        TWO_PI / t.wavenumber,
                        wp.exp(-x * x / (2.0 * TWO_PI)),
                    )
                    # Rays in one spot share its phase: each carries omega / sqrt(spot solid
                    # angle), so a spot's field converges to sqrt(its solid angle) as rays
                    # grow (sparse rays: sqrt(omega) each, an incoherent sum).
                    spots = spots_per_edge(h.area, PI / t.wavenumber)  # lambda / 2
                    spot = h.area * 2.0 / float(spots * spots)
                    if spots == 1:
                        spot = h.area * VERTEX_FIELD_FACES
                    mesh = scene.rooms[room]
                    face = h.face
                    key = 0
                    if h.face >= BODY_FACE:
                        mesh = scene.bodies[frame]
                        face = h.face - BODY_FACE
                        key = BODY_VERTEX_KEY
                    corners = scene.field_corners[wp.where(spots >= 2, 1, 0)]
                    field = surface_phasor(mesh, face, h.face, key, h.u, h.v, spots, salt, corners)
                    spot = spot * cos_i / (travelled * travelled)
                    share = omega / wp.sqrt(wp.max(spot, omega))
                    diff = t.diffuse_scale * g * gamma * wp.sqrt(frac * cos_o) * share / r_o
                    a = chain * vis
                    slots.vertex_point[out_row, base + j] = to_radar * (
                        p + cell.shift - radar_position
                    )
                    slots.vertex_length[out_row, base + j] = travelled + wp.dot(d, cell.shift)
                    slots.vertex_amplitude[out_row, base + j] = wp.vec2(
                        a * (spec * cell.weight + diff * field[0]),
                        a * diff * field[1],
                    )
        if j == t.bounces - 1:
            break
        pos = p
        # Where leg j + 1 ends if its queries find nothing: as far as they reach.
        far = p + d * (t.max_distance - travelled)
        if ((code >> j) & 1) == 0:
            chain *= gamma * wp.sqrt(1.0 - frac)
            d = d - n * (2.0 * wp.dot(d, n))
            sa = sa - n * (2.0 * wp.dot(sa, n))
            se = se - n * (2.0 * wp.dot(se, n))
            pos = p + n * EPS
            far = p + d * (t.max_distance - travelled)
        else:
            # Into the solid, to its exit face, and out.
            chain *= mats.transmission[m]
            if chain < MIN_AMPLITUDE:
                break  # metal and other opaque faces: no query for nothing
            inner = closest_hit(scene, frame, p + d * EPS, d, t.max_distance - travelled)
            made += 1
            if log:
                mask_legs = mask_legs | (1 << (leg + j + 1))
                slots.leg_end[frame, r * legs + 1 + leg + j + 1] = far
            if inner.found == 0:
                break
            me = inner.material
            chain *= mats.transmission[me] * wp.exp(-mats.attenuation[me] * inner.t)
            travelled += inner.t + EPS
            pos = p + d * (inner.t + 2.0 * EPS)
        if chain < MIN_AMPLITUDE:
            break
        j += 1
        cur = next_vertex(
            scene, frame, mats, pos, d, chain, travelled, t.max_distance, cur.steps, max_steps
        )
        if log:
            mask_legs = mask_legs | (1 << (leg + j))
            slots.leg_end[frame, r * legs + 1 + leg + j] = wp.where(cur.found == 1, cur.point, far)
    made += cur.steps - first.steps  # this sequence's own next-vertex queries
    return made, mask_legs, mask_vis


@wp.kernel(launch_bounds=(TRACE_BLOCK, 1))
def trace_paths(
    scene: Scene,
    mats: Materials,
    t: Tracing,
    items: wp.array(dtype=wp.vec3i),
    compact: int,
    slots: PathSlots,
):
    """Thread (row, ray r): follows every choice sequence ``code`` of the ray in turn (they share
    the first vertex, found once) and writes up to ``bounces`` vertices at slots
    ((r * 2^(bounces-1) + code) * bounces + j) of ``row``: the vertex point in the radar frame, the
    path length [m] from the transmitter to it, and its complex amplitude toward the receiver (0:
    none). The names below are the fields of ``t`` (:class:`Tracing`) and of ``slots``
    (:class:`PathSlots`).

    Per room (``scene.row_room[row]``), world frame: ``origins`` the transmitter, which is also the
    receiver for visibility; ``boresights``; ``directions`` [rooms, rays] the primary rays; the
    radar's position and rotation (radar-frame axes as columns), to record vertices in its frame.
    ``row_salt`` seeds each row's diffuse phases. Rays ``r`` < ``grid_rays`` are the field of
    view's (one per cell of an azimuth x elevation grid of cells ``cell_azimuth`` x
    ``cell_elevation`` [rad]); the others cover row ``row``'s boxes of bodies, ``body_box[row,
    b]`` (azimuth and elevation [rad] from, then to, in the radar frame, as seen from the
    transmitter; all zeros: none), box b with its own finer grid of ``body_grid[row, b]`` = (rays
    across azimuth, across elevation, the first of them as r - ``grid_rays``), jittered by
    ``body_jitter`` [cells]; one of them is traced only if it meets one of the row's world boxes
    around the bodies' parts, [``part_lo``, ``part_hi``] [m] (boxes 1 to ``part_count[row]`` - 1,
    box 0 around them all; ``part_count`` 0: no test), since elsewhere its first vertex is not on
    a body. A path whose first vertex lies on a body is counted from the boxes' rays where its
    ray lies in a box, and from the field of view's elsewhere (the boxes span the bodies, so that
    is nowhere); every other path from the field of view's rays: an unbiased
    estimate that puts the dense rays where the returns vary fastest. ``specular_scale`` =
    sqrt(Pt) / (4 pi); ``diffuse_scale`` = sqrt(Pt lambda^2 / (4 pi)^3); ``wavenumber`` k = 2
    pi / lambda [rad/m]; ``max_distance`` [m] is the longest round-trip path the IF band holds (2
    x maximum range). ``queries`` [row, ray]: the closest-hit queries (each of the room, then of
    the row's bodies) the ray's thread made, to compare with the one of a bare query kernel.

    Thread i traces row and ray ``items[i]`` = (row, ray, sequences), following only the choice
    sequences ``code`` whose bit is set in ``sequences`` (the others' slots are left 0; ``items``
    empty: row i // rays, ray i % rays, rays = ``queries.shape[1]``, every sequence) and writes its
    slots as ray i of row 0 of the vertex arrays when ``compact`` is 1, at its own row and ray
    otherwise. ``leg_end`` and ``leg_mask`` [row, ...] (both empty: not written) record where the
    ray's queries went, for :func:`flag_rays`: the end of leg 0 (from the transmitter to the first
    vertex, or as far as the query reached) at slot r L (L = 1 + 2^(K-1) (K - 1)), the end of leg j
    >= 1 of sequence ``code`` at slot r L + 1 + code (K - 1) + j - 1, and per ray the bits (that
    index - 1) of the legs queried (x) and of the vertices at their ends that cast a visibility ray
    to the receiver (y).
    """
    i = wp.tid()
    frame = i // slots.queries.shape[1]
    r = i - frame * slots.queries.shape[1]
    codes = 1 << (t.bounces - 1)
    sequences = (1 << codes) - 1
    if items.shape[0] > 0:
        frame = items[i][0]
        r = items[i][1]
        sequences = items[i][2]
    out_row, out_ray = _out_slot(compact, frame, r, i)
    head = start_path(scene, mats, t, frame, r, out_row, out_ray, slots)
    if head.alive == 0:
        return
    made = head.first.steps  # closest-hit queries: next_vertex counts its own in ``steps``
    mask_legs = int(0)
    mask_vis = int(0)
    for code in range(codes):
        if ((sequences >> code) & 1) == 0:
            continue
        more, legs_bits, vis_bits = follow_sequence(
            scene, mats, t, head, code, frame, r, out_row, out_ray, slots
        )
        made += more
        mask_legs = mask_legs | legs_bits
        mask_vis = mask_vis | vis_bits
    slots.queries[frame, r] = made
    if slots.leg_end.shape[0] > 0:
        slots.leg_mask[frame, r] = wp.vec2i(mask_legs, mask_vis)


@wp.kernel
def trace_first(
    scene: Scene,
    mats: Materials,
    t: Tracing,
    items: wp.array(dtype=wp.vec3i),
    compact: int,
    slots: PathSlots,
    heads: wp.array(dtype=PathHead),
    pair_flags: wp.array(dtype=wp.int32),
):
    """The wavefront's first step, for ``items`` (n of them; as :func:`trace_paths` takes them):
    thread i takes item i's ray to its first vertex (:func:`start_path`), keeps its start in
    ``heads[i]`` and sets pair_flags[code n + i] to 1 for each of its choice sequences ``code``
    to follow (an alive start, the item's bit set), 0 for the others. :func:`list_pairs` lists
    them, :func:`trace_sequences` follows them: thread after thread busy with one sequence, where
    one thread per ray left most of a warp's threads idle (a ray over the bodies' boxes that
    misses them, a ray with one sequence to follow beside one with two)."""
    i = wp.tid()
    n = items.shape[0]
    codes = 1 << (t.bounces - 1)
    frame = items[i][0]
    r = items[i][1]
    sequences = items[i][2]
    out_row, out_ray = _out_slot(compact, frame, r, i)
    head = start_path(scene, mats, t, frame, r, out_row, out_ray, slots)
    heads[i] = head
    for code in range(codes):
        follow = head.alive == 1 and ((sequences >> code) & 1) == 1
        pair_flags[code * n + i] = wp.where(follow, 1, 0)


@wp.kernel
def list_pairs(
    pair_flags: wp.array(dtype=wp.int32),
    offsets: wp.array(dtype=wp.int32),
    items: int,
    pairs: wp.array(dtype=wp.vec2i),
):
    """pairs[offsets[k] - 1] = (item, code) of every flagged k = code ``items`` + item of
    :func:`trace_first` (``offsets`` the inclusive prefix sum of ``pair_flags``): the choice
    sequences to follow, sequence 0 of every item first, in the items' order."""
    k = wp.tid()
    if pair_flags[k] == 1:
        code = k // items
        pairs[offsets[k] - 1] = wp.vec2i(k - code * items, code)


@wp.kernel(launch_bounds=(TRACE_BLOCK, 1))
def trace_sequences(
    scene: Scene,
    mats: Materials,
    t: Tracing,
    items: wp.array(dtype=wp.vec3i),
    compact: int,
    slots: PathSlots,
    heads: wp.array(dtype=PathHead),
    pairs: wp.array(dtype=wp.vec2i),
    offsets: wp.array(dtype=wp.int32),
):
    """The wavefront's second step: thread k follows pair k = (item i, sequence ``code``) of
    :func:`list_pairs` from ``heads[i]`` (:func:`follow_sequence`), writing what
    :func:`trace_paths` writes for it, and adds its queries to the item's in ``queries`` (threads
    from the count of pairs, the last of ``offsets``, on have none)."""
    k = wp.tid()
    if k >= offsets[offsets.shape[0] - 1]:
        return
    i = pairs[k][0]
    code = pairs[k][1]
    frame = items[i][0]
    r = items[i][1]
    out_row, out_ray = _out_slot(compact, frame, r, i)
    more, legs_bits, vis_bits = follow_sequence(
        scene, mats, t, heads[i], code, frame, r, out_row, out_ray, slots
    )
    wp.atomic_add(slots.queries, frame, r, more)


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
def _cmul(a: wp.vec2, b: wp.vec2) -> wp.vec2:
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
        acc += _cmul(c, _phasor(phase))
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
        v = _cmul(
            c, _phasor(_cycles_to_phase(start_frequency * tau - HALF_F64 * slope * tau * tau))
        )
        rot = _phasor(_cycles_to_phase(slope * tau * sample_period))
        for n in range(num_samples):
            if tau_step > 0.0:
                noise = _phasor(_residual_phase_noise(phase_noise, f, n, wp.float32(tau), tau_step))
                out[f, a, n] = out[f, a, n] + _cmul(v, noise)
            else:
                out[f, a, n] = out[f, a, n] + v
            v = _cmul(v, rot)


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
            wp.atomic_add(bins, out_row, a, k, _cmul(c, _phasor(_cycles_to_phase(cycles))))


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


FLAG_BLOCK = wp.constant(32)  # rays of a block of :func:`flag_rays`' threads


@wp.kernel
def flag_rays(
    row_cache: wp.array(dtype=wp.int32),
    row_room: wp.array(dtype=wp.int32),
    origins: wp.array(dtype=wp.vec3),
    box_count: wp.array(dtype=wp.int32),
    box_lo: wp.array2d(dtype=wp.vec3),
    box_hi: wp.array2d(dtype=wp.vec3),
    bounces: int,
    leg_end: wp.array2d(dtype=wp.vec3),
    leg_mask: wp.array2d(dtype=wp.vec2i),
    grid_rays: int,
    flags: wp.array(dtype=wp.int32),
    sequences: wp.array(dtype=wp.int32),
):
    """Thread (block, row, lane) for ray = FLAG_BLOCK block + lane of the field of view's grid of
    ``grid_rays`` (the rays of a row's block are neighbours in a warp, and the rows of a
    block follow each other, so a ray's legs come from memory once, not once per row: a thread
    per (row, ray) swept the whole room trace's legs per row, with 19 % L2 hits on an H100, and
    took 0.065 instead of 0.055 ms per frame at the render benchmark's budget):
    flags[row * rays + ray] = 1
    where the row's trace with bodies may differ from its trace without them (``leg_*`` of row
    ``row_cache[row]``, :func:`trace_paths`), 0 elsewhere, and ``sequences`` the bits of the
    choice sequences that may differ: every sequence of a ray whose first leg meets one of the
    row's world boxes [``box_lo``, ``box_hi``] [m] around its bodies' parts (boxes 1 to
    ``box_count[row]`` - 1, box 0 around them all; ``box_count`` 0: no bodies, nothing to trace
    again), else those of the ray's sequences one of whose own queried legs or visibility rays
    meets one (each sequence queries its own legs from the shared first vertex on). Elsewhere
    every query of the trace with bodies misses the bodies, so it finds what the trace without
    them found, bit for bit. The rays over the bodies' boxes are :func:`flag_body_rays`'."""
    block, row, lane = wp.tid()
    r = block * FLAG_BLOCK + lane
    if r >= grid_rays:
        return
    rays = flags.shape[0] // row_cache.shape[0]
    i = row * rays + r
    boxes = box_count[row]
    codes = 1 << (bounces - 1)
    flags[i] = 0
    sequences[i] = 0
    if boxes == 0:
        return
    origin = origins[row_room[row]]
    cache = row_cache[row]
    legs = 1 + codes * (bounces - 1)
    first = leg_end[cache, r * legs]
    if _leg_meets_boxes(origin, first, box_lo, box_hi, row, boxes):
        flags[i] = 1
        sequences[i] = (1 << codes) - 1
        return
    mask = leg_mask[cache, r]
    changed = int(0)
    for code in range(codes):
        start = first
        for j in range(1, bounces):
            bit = code * (bounces - 1) + j - 1
            if ((mask[0] >> bit) & 1) == 0:
                break
            end = leg_end[cache, r * legs + 1 + bit]
            meets = _leg_meets_boxes(start, end, box_lo, box_hi, row, boxes)
            if not meets and ((mask[1] >> bit) & 1) == 1:
                meets = _leg_meets_boxes(end, origin, box_lo, box_hi, row, boxes)
            if meets:
                changed = changed | (1 << code)
                break
            start = end
    if changed != 0:
        flags[i] = 1
        sequences[i] = changed


@wp.kernel
def flag_body_rays(
    row_room: wp.array(dtype=wp.int32),
    origins: wp.array(dtype=wp.vec3),
    box_count: wp.array(dtype=wp.int32),
    box_lo: wp.array2d(dtype=wp.vec3),
    box_hi: wp.array2d(dtype=wp.vec3),
    grid_rays: int,
    body_box: wp.array2d(dtype=wp.vec4),
    body_grid: wp.array2d(dtype=wp.vec3i),
    body_jitter: wp.array(dtype=wp.vec2),
    radar_rotations: wp.array(dtype=wp.mat33),
    max_distance: float,
    bounces: int,
    flags: wp.array(dtype=wp.int32),
    sequences: wp.array(dtype=wp.int32),
):
    """Thread (row, k), one per ray over the bodies' boxes, ray ``grid_rays`` + k of the row
    (``body_*`` and the rooms' ``radar_rotations``, as :func:`trace_paths` takes them): such a
    ray has no trace without bodies, so flags[row * rays + ray] = 1 and every choice sequence's
    bit in ``sequences`` where its primary leg, ``max_distance`` [m] long, meets one of the boxes
    around the row's bodies' parts (as :func:`flag_rays` takes them), 0 elsewhere (rays that
    :func:`trace_paths` would leave without a path)."""
    row, k = wp.tid()
    rays = flags.shape[0] // row_room.shape[0]
    i = row * rays + grid_rays + k
    flags[i] = 0
    sequences[i] = 0
    if box_count[row] == 0:
        return
    room = row_room[row]
    codes = 1 << (bounces - 1)
    ray = body_ray(body_box, body_grid, body_jitter, radar_rotations[room], row, k)
    if ray.found == 1:
        if _meets_parts(origins[room], ray.direction, max_distance, box_count, box_lo, box_hi, row):
            flags[i] = 1
            sequences[i] = (1 << codes) - 1


@wp.kernel
def list_flagged(
    flags: wp.array(dtype=wp.int32),
    sequences: wp.array(dtype=wp.int32),
    offsets: wp.array(dtype=wp.int32),
    rays: int,
    items: wp.array(dtype=wp.vec3i),
):
    """items[offsets[i] - 1] = (row, ray, its sequences to trace) of every flagged i = row *
    ``rays`` + ray, in order (``offsets`` the inclusive prefix sum of ``flags``)."""
    i = wp.tid()
    if flags[i] == 1:
        row = i // rays
        items[offsets[i] - 1] = wp.vec3i(row, i - row * rays, sequences[i])


@wp.kernel
def every_ray(
    rows: wp.array(dtype=wp.int32),
    rays: int,
    sequences: int,
    items: wp.array(dtype=wp.vec3i),
):
    """items[i] = (rows[i // ``rays``], i % ``rays``, ``sequences``): every ray of each row in
    ``rows``, as :func:`trace_paths` takes items."""
    i = wp.tid()
    k = i // rays
    items[i] = wp.vec3i(rows[k], i - k * rays, sequences)


@wp.kernel
def item_kinds(
    items: wp.array(dtype=wp.vec3i),
    grid_rays: int,
    kinds: wp.array(dtype=wp.int32),
    order: wp.array(dtype=wp.int32),
):
    """kinds[i] = what item i = (row, ray, sequences) of :func:`list_flagged` asks of
    :func:`trace_paths`'s thread, 2 x sequences + (1 for a ray over the bodies' boxes, 0 for one
    of the field of view's grid of ``grid_rays``), and order[i] = i: what a stable sort of the
    items by kind keys on, so the threads of a warp follow the same choice sequences."""
    i = wp.tid()
    item = items[i]
    kinds[i] = 2 * item[2] + wp.where(item[1] >= grid_rays, 1, 0)
    order[i] = i


@wp.kernel
def gather_items(
    items: wp.array(dtype=wp.vec3i),
    order: wp.array(dtype=wp.int32),
    out: wp.array(dtype=wp.vec3i),
):
    """out[i] = items[order[i]]."""
    i = wp.tid()
    out[i] = items[order[i]]
