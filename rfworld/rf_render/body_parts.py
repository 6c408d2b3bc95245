"""The parts of a body mesh (its connected pieces) and the world boxes around them, which decide
which rays of a room's paths without bodies the renderer traces again."""

from __future__ import annotations

import hashlib

import numpy as np

PART_BOX_MARGIN_M = 0.005
"""[m] widening on every side of the world boxes around the bodies' parts that decide which rays
of the room's paths without bodies are traced again (far above the rounding of a hit point)."""

MAX_PART_BOXES = 64
"""World boxes around the bodies' parts (connected pieces of their mesh) per row, at most; more
parts share boxes (consecutive parts in the mesh's order, so one person's parts go together)."""


MESH_PARTS: dict = {}  # (vertices, digest of the faces) -> mesh_parts' result


def mesh_parts(faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The connected parts of a mesh with ``faces`` [F, 3] over ``num_vertices`` vertices, at
    most MAX_PART_BOXES - 1 (consecutive parts, in the order of their first vertex, share one
    beyond that). Computed once per topology in a process (every sequence of a corpus shares the
    body's; the labelling takes tens of ms).

    Returns:
      (vertices [V'] of the faces, part by part; the index in it where each part starts [P]).
    """
    key = topology(faces, num_vertices)
    if key not in MESH_PARTS:
        if len(MESH_PARTS) >= 16:
            MESH_PARTS.clear()
        MESH_PARTS[key] = label_parts(np.asarray(faces, np.int64), num_vertices)
    return MESH_PARTS[key]


def topology(faces: np.ndarray, num_vertices: int) -> tuple:
    """A key of a mesh's topology: its vertex count, faces' shape and their digest."""
    faces = np.ascontiguousarray(faces, np.int64)
    return (num_vertices, faces.shape, hashlib.sha1(faces.tobytes()).hexdigest())


def label_parts(faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mesh_parts`, computed."""
    label = np.arange(num_vertices)
    while True:  # every vertex takes its faces' lowest label until none changes
        low = label[faces].min(axis=1)
        nxt = label.copy()
        for k in range(3):
            np.minimum.at(nxt, faces[:, k], low)
        nxt = nxt[nxt]
        if np.array_equal(nxt, label):
            break
        label = nxt
    used = np.unique(faces)
    order = used[np.argsort(label[used], kind="stable")]
    starts = np.flatnonzero(np.r_[True, np.diff(label[order]) != 0])
    per_box = -(-len(starts) // (MAX_PART_BOXES - 1))
    return order, starts[::per_box]


def part_boxes(vertices: np.ndarray, parts: tuple[np.ndarray, np.ndarray], out: np.ndarray) -> int:
    """Writes the world boxes around the bodies' parts of each row, from its vertices [rows, V, 3]
    [m]: ``out`` [rows, MAX_PART_BOXES, (low, high), 3] gets the box around them all at 0 and
    each part's at 1 to P, each PART_BOX_MARGIN_M wider. Returns the boxes per row, 1 + P."""
    order, starts = parts
    v = vertices[:, order]
    lo = np.minimum.reduceat(v, starts, axis=1) - PART_BOX_MARGIN_M
    hi = np.maximum.reduceat(v, starts, axis=1) + PART_BOX_MARGIN_M
    out[:, 0, 0], out[:, 0, 1] = lo.min(axis=1), hi.max(axis=1)
    out[:, 1 : 1 + len(starts), 0], out[:, 1 : 1 + len(starts), 1] = lo, hi
    return 1 + len(starts)
