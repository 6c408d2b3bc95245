"""The parts of a body mesh (rfworld.rf_render.body_parts)."""

import numpy as np

from rfworld.rf_render.body_parts import mesh_parts
from rfworld.sim.mesh import box_mesh


def test_mesh_parts_are_the_connected_pieces_labelled_once_per_topology():
    """Two boxes and a lone triangle: three parts, each listing its own vertices; the labelling
    is done once per topology (the same faces again give the same arrays back)."""
    v0, f0 = box_mesh(np.zeros(3), np.ones(3))
    v1, f1 = box_mesh(np.full(3, 5.0), np.ones(3))
    faces = np.concatenate([f0, f1 + len(v0), [[16, 17, 18]]])
    order, starts = mesh_parts(faces, 20)  # vertex 19 belongs to no face
    parts = np.split(order, starts[1:])
    assert [sorted(p) for p in parts] == [list(range(8)), list(range(8, 16)), [16, 17, 18]]
    again = mesh_parts(faces.copy(), 20)
    assert again[0] is order and again[1] is starts
