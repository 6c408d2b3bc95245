"""Rooms: a shoebox with walls, floor, ceiling and a table, and the radar mounted on one wall.

World frame: z up, the room interior spans [0, width] x [0, depth] x [0, height] [m]. The radar sits on
the wall y = 0 and looks along +y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.furniture import place_parts
from rfworld.sim.mesh import Mesh, box_mesh, merge_parts

WALL_THICKNESS_M = 0.12
"""Thickness [m] of walls, floor and ceiling slabs."""


@dataclass(frozen=True)
class Furniture:
    """A piece of furniture as a footprint on the floor.

    Attributes:
      kind: e.g. ``"table"``.
      center_xy: (2,) footprint centre [m].
      size: (3,) footprint width, depth and height [m] (before ``yaw``).
      yaw: rotation about +z [rad].
    """

    kind: str
    center_xy: tuple[float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    @property
    def front(self) -> np.ndarray:
        """(2,) unit vector of the side a person uses (local +y)."""
        return np.array([-np.sin(self.yaw), np.cos(self.yaw)])

    def footprint_corners(self, margin: float = 0.0) -> np.ndarray:
        """[4, 2] footprint corners [m], grown by ``margin`` [m]."""
        hx, hy = self.size[0] / 2 + margin, self.size[1] / 2 + margin
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center_xy)


@dataclass(frozen=True)
class RadarMount:
    """Where the radar is: ``position`` (3,) [m] and ``rotation`` [3, 3] world-from-radar.

    The radar frame has x to the right (the horizontal array's axis), y along boresight and z up (the
    vertical array's axis). ``rotation[:, 1]`` is boresight in world coordinates.
    """

    position: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True)
class Room:
    """A furnished room.

    Attributes:
      name: room id, unique within a corpus.
      kind: room type, e.g. ``"shoebox"``.
      size: (3,) interior width (x), depth (y) and height (z) [m].
      furniture: the furniture pieces.
      mesh: every surface, one material per triangle.
      radar: the radar mount.
      wall_material: material of the walls.
      openings: doors and windows (``rfworld.sim.room_generator.Opening``).
      through_wall: True when the radar sits behind wall 0, outside the room.
    """

    name: str
    kind: str
    size: tuple[float, float, float]
    furniture: tuple[Furniture, ...]
    mesh: Mesh
    radar: RadarMount
    wall_material: str = "drywall"
    openings: tuple = ()
    through_wall: bool = False

    def obstacles(self, margin: float) -> list[np.ndarray]:
        """Footprints [4, 2] [m] a walking person must stay out of, grown by ``margin`` [m]."""
        return [f.footprint_corners(margin) for f in self.furniture]


def shoebox_room(
    name: str,
    size: tuple[float, float, float] = (5.0, 6.0, 2.7),
    table_center_xy: tuple[float, float] | None = None,
    radar_height_m: float = 1.2,
) -> Room:
    """A rectangular room with drywall walls and ceiling, a concrete floor and one wooden table.

    Args:
      name: room id.
      size: interior width, depth, height [m]; width and depth in [3, 10], height in [2.2, 4].
      table_center_xy: table position [m]; default against the right wall, mid-depth.
      radar_height_m: radar height above the floor [m], in [0.5, height - 0.2].
    """
    width, depth, height = (float(v) for v in size)
    if not (3.0 <= width <= 10.0 and 3.0 <= depth <= 10.0 and 2.2 <= height <= 4.0):
        raise InputError(f"room size {size} m is outside [3, 10] x [3, 10] x [2.2, 4] m")
    if not 0.5 <= radar_height_m <= height - 0.2:
        raise InputError(f"radar height {radar_height_m} m is outside [0.5, {height - 0.2}] m")
    t = WALL_THICKNESS_M
    parts = [
        (*box_mesh([width / 2, depth / 2, -t / 2], [width + 2 * t, depth + 2 * t, t]), "concrete"),
        (
            *box_mesh([width / 2, depth / 2, height + t / 2], [width + 2 * t, depth + 2 * t, t]),
            "drywall",
        ),
        (*box_mesh([width / 2, -t / 2, height / 2], [width + 2 * t, t, height]), "drywall"),
        (*box_mesh([width / 2, depth + t / 2, height / 2], [width + 2 * t, t, height]), "drywall"),
        (*box_mesh([-t / 2, depth / 2, height / 2], [t, depth, height]), "drywall"),
        (*box_mesh([width + t / 2, depth / 2, height / 2], [t, depth, height]), "drywall"),
    ]
    if table_center_xy is None:
        table_center_xy = (width - 0.9, depth * 0.55)
    table = Furniture("table", tuple(table_center_xy), (1.2, 0.8, 0.75), 0.0)
    parts += place_parts(table.kind, table.size, table.center_xy, table.yaw)
    radar = RadarMount(
        position=np.array([width / 2, 0.02, radar_height_m]),
        rotation=np.eye(3),
    )
    return Room(
        name=name,
        kind="shoebox",
        size=(width, depth, height),
        furniture=(table,),
        mesh=merge_parts(parts),
        radar=radar,
    )
