"""Geometry queries of the tracer: the nearest hit in a row's room and bodies, the visibility of a
way back to the receiver through the solids it crosses, the next scattering vertex of a path, and
segment-box tests against the boxes around the bodies' parts."""

from __future__ import annotations

import warp as wp

from rfworld.rf_render.kernels.geometry import (
    BODY_FACE,
    EPS,
    MAX_CROSSINGS,
    MIN_AMPLITUDE,
    Hit,
    Materials,
    Scene,
)
from rfworld.rf_render.kernels.options import KERNEL_OPTIONS

wp.set_module_options(KERNEL_OPTIONS)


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
def leg_meets_boxes(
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


@wp.func
def meets_parts(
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
    return leg_meets_boxes(origin, origin + d * max_distance, part_lo, part_hi, row, boxes)
