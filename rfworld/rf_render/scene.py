"""What the renderer takes: plain triangle meshes with material ids, and the radar's pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError


@dataclass(frozen=True)
class TriangleMesh:
    """A static triangle mesh; one with no faces is free space (nothing but the bodies returns).

    Attributes:
      vertices: [num_vertices, 3] float32 positions [m], world frame.
      faces: [num_faces, 3] int32 vertex indices.
      material_ids: [num_faces] int32 ids into the renderer's material table.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material_ids: np.ndarray

    def __post_init__(self):
        v, f, m = self.vertices, self.faces, self.material_ids
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or m.shape != (len(f),):
            raise InputError(
                f"mesh arrays must be vertices [V, 3], faces [F, 3], material_ids [F] "
                f"(got {v.shape}, {f.shape}, {m.shape})"
            )
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise InputError("mesh faces index vertices out of range")


@dataclass(frozen=True)
class BodySequence:
    """Deforming bodies over time: fixed topology, vertices per frame.

    Attributes:
      vertices: [num_frames, num_vertices, 3] float32 positions [m], world frame (all people).
      faces: [num_faces, 3] int32.
      material_ids: [num_faces] int32.
      reflectivity: [num_faces] float32 factor on the material's reflection amplitude [1]
        (clothing); None means 1 everywhere.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material_ids: np.ndarray
    reflectivity: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return int(self.vertices.shape[0])


@dataclass(frozen=True)
class RadarPose:
    """The radar in the world: ``position`` (3,) [m] and ``rotation`` [3, 3] world-from-radar."""

    position: np.ndarray
    rotation: np.ndarray

    def to_radar(self, points_world: np.ndarray) -> np.ndarray:
        """World points [..., 3] [m] in radar coordinates [..., 3] [m]."""
        return (np.asarray(points_world) - self.position) @ self.rotation

    def to_world(self, points_radar: np.ndarray) -> np.ndarray:
        """Radar-frame points [..., 3] [m] in world coordinates [..., 3] [m]."""
        return np.asarray(points_radar) @ self.rotation.T + self.position
