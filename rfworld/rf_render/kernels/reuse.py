"""Re-trace flagging: which rays and choice sequences a frame's bodies can change.

The room is static: a ray whose every query misses a frame's bodies finds what it finds in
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

import warp as wp

from rfworld.rf_render.kernels.options import KERNEL_OPTIONS
from rfworld.rf_render.kernels.paths import body_ray
from rfworld.rf_render.kernels.queries import leg_meets_boxes, meets_parts

wp.set_module_options(KERNEL_OPTIONS)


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
    block follow each other, so a ray's legs come from memory once, not once per row, where a
    thread per (row, ray) swept the whole room trace's legs per row, mostly missing the cache):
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
    if leg_meets_boxes(origin, first, box_lo, box_hi, row, boxes):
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
            meets = leg_meets_boxes(start, end, box_lo, box_hi, row, boxes)
            if not meets and ((mask[1] >> bit) & 1) == 1:
                meets = leg_meets_boxes(end, origin, box_lo, box_hi, row, boxes)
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
        if meets_parts(origins[room], ray.direction, max_distance, box_count, box_lo, box_hi, row):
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
