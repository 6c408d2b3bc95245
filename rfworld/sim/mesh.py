"""Triangle meshes with a material name per triangle: what the simulator hands to the renderer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh


@dataclass(frozen=True)
class Mesh:
    """A triangle soup with one material per triangle.

    Attributes:
      vertices: [num_vertices, 3] float32 positions [m] in the world frame (z up).
      faces: [num_faces, 3] int32 vertex indices, counter-clockwise seen from outside.
      material_index: [num_faces] int32 index into ``material_names``.
      material_names: the materials used, e.g. ``("drywall", "wood")``.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material_index: np.ndarray
    material_names: tuple[str, ...]

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])


CONTACT_GAP_M = 1.0e-3
"""Air gap [m] between boxes that touch: :func:`box_mesh` makes each box this much shorter along
each edge (half of it off each face). Touching boxes (a wall on the floor slab, a table top on
its legs) would otherwise share coincident faces of opposite normals, and which of the two a ray
meets first would be the ray tracer's BVH's choice (a CPU and a GPU build of it disagree), not
the geometry's. The gap is ten times the tracer's restart offset and far below a wavelength."""


def box_mesh(
    center: np.ndarray, size: np.ndarray, yaw: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned (then yawed) box, :data:`CONTACT_GAP_M` shorter than ``size`` along each
    edge.

    Args:
      center: (3,) box centre [m].
      size: (3,) full edge lengths [m], each over 2 x :data:`CONTACT_GAP_M`.
      yaw: rotation about +z [rad].

    Returns:
      vertices [8, 3] float64 [m] and faces [12, 3] int64.
    """
    extents = np.asarray(size, dtype=float) - CONTACT_GAP_M
    if extents.shape != (3,) or (extents < CONTACT_GAP_M).any():
        raise ValueError(f"box size {size} m: need 3 edge lengths over {2 * CONTACT_GAP_M} m")
    box = trimesh.creation.box(extents=extents)
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    vertices = box.vertices @ rot.T + np.asarray(center, dtype=float)
    return vertices, np.asarray(box.faces)


def merge_parts(parts: list[tuple[np.ndarray, np.ndarray, str]]) -> Mesh:
    """Concatenates (vertices, faces, material name) parts into one :class:`Mesh`."""
    names: list[str] = []
    all_v, all_f, all_m = [], [], []
    offset = 0
    for vertices, faces, material in parts:
        if material not in names:
            names.append(material)
        all_v.append(np.asarray(vertices, dtype=np.float32))
        all_f.append(np.asarray(faces, dtype=np.int64) + offset)
        all_m.append(np.full(len(faces), names.index(material), dtype=np.int32))
        offset += len(vertices)
    return Mesh(
        vertices=np.concatenate(all_v).astype(np.float32),
        faces=np.concatenate(all_f).astype(np.int32),
        material_index=np.concatenate(all_m),
        material_names=tuple(names),
    )
