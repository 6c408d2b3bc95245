"""Procedural rooms: five room types with walls, doors, windows, materials and furniture, and the
radar on the wall y = 0 (inside the room, or behind that wall in the adjacent room).

Walls are indexed 0: y = 0 (the radar wall), 1: x = W, 2: y = D, 3: x = 0. Furniture is placed by
rejection sampling: no two footprints overlap, doorways and the radar's near field stay clear, and
the walkable floor (a person's centre keeps ``BODY_RADIUS_M`` from everything) stays one connected
region that reaches the door and the space in front of the radar.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.furniture import KINDS, place_parts
from rfworld.sim.mesh import box_mesh, merge_parts
from rfworld.sim.navigation import BODY_RADIUS_M, CELL_M, floor_grid
from rfworld.sim.room import WALL_THICKNESS_M, Furniture, RadarMount, Room

WALL_MATERIALS = ("drywall", "brick", "concrete", "wood")
WALL_MATERIAL_WEIGHTS = (0.5, 0.2, 0.2, 0.1)
DOOR_WIDTH_M = 0.9
DOOR_HEIGHT_M = 2.1
ROOM_HEIGHT_RANGE_M = (2.5, 3.0)
MAX_LAYOUTS = 30
"""Furniture layouts tried before giving up on a room."""
CHAIR_PULL_M = (0.3, 0.45)
"""How far [m] chairs at a table or desk stand pulled out from its edge."""
RADAR_KEEPOUT_M = 1.0
"""Depth [m] in front of the radar kept free of furniture."""


@dataclass(frozen=True)
class RoomKind:
    """A room type: interior size ranges [m] and furniture as (kind, min count, max count)."""

    name: str
    width_range_m: tuple[float, float]
    depth_range_m: tuple[float, float]
    furniture: tuple[tuple[str, int, int], ...]


ROOM_KINDS: dict[str, RoomKind] = {
    k.name: k
    for k in (
        RoomKind(
            "living_room",
            (4.0, 8.0),
            (3.5, 6.0),
            (
                ("sofa", 1, 1),
                ("tv", 1, 1),
                ("coffee_table", 0, 1),
                ("shelf", 0, 2),
                ("cabinet", 0, 1),
                ("table", 0, 1),
                ("chair", 0, 2),
            ),
        ),
        RoomKind(
            "bedroom",
            (3.0, 5.0),
            (3.0, 5.0),
            (
                ("bed", 1, 1),
                ("nightstand", 0, 2),
                ("wardrobe", 0, 1),
                ("desk", 0, 1),
                ("chair", 0, 1),
            ),
        ),
        RoomKind(
            "office",
            (3.0, 6.0),
            (3.0, 5.0),
            (("desk", 1, 2), ("chair", 1, 2), ("shelf", 0, 2), ("cabinet", 0, 2)),
        ),
        RoomKind(
            "kitchen",
            (3.0, 5.0),
            (3.0, 4.5),
            (("counter", 1, 2), ("fridge", 1, 1), ("oven", 0, 1), ("table", 1, 1), ("chair", 1, 3)),
        ),
        RoomKind("corridor", (3.0, 3.5), (5.0, 8.0), (("shelf", 0, 2), ("cabinet", 0, 2))),
    )
}
"""Every room type by name."""


@dataclass(frozen=True)
class Opening:
    """A hole in wall ``wall`` from ``start_m`` to ``stop_m`` along it and ``z0_m`` to ``z1_m`` up;
    ``kind`` is "door" (left open) or "window" (a glass pane)."""

    kind: str
    wall: int
    start_m: float
    stop_m: float
    z0_m: float
    z1_m: float


def _wall_frame(wall: int, width: float, depth: float):
    """(origin, along unit vector, inward normal, length) of a wall's inner face."""
    return {
        0: (np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), width),
        1: (np.array([width, 0.0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), depth),
        2: (np.array([width, depth]), np.array([-1.0, 0.0]), np.array([0.0, -1.0]), width),
        3: (np.array([0.0, depth]), np.array([0.0, -1.0]), np.array([1.0, 0.0]), depth),
    }[wall]


WALL_YAW = {0: 0.0, 1: np.pi / 2, 2: np.pi, 3: -np.pi / 2}
"""Yaw [rad] of furniture whose back is against each wall (its front, local +y, faces inward)."""


def _wall_boxes(wall, width, depth, height, openings, material):
    """Boxes of one wall, split around its openings, plus window panes."""
    origin, along, normal, length = _wall_frame(wall, width, depth)
    t = WALL_THICKNESS_M
    own = sorted((o for o in openings if o.wall == wall), key=lambda o: o.start_m)
    # The wall box runs past both corners by t so walls meet without gaps.
    cuts = [-t] + [v for o in own for v in (o.start_m, o.stop_m)] + [length + t]
    parts = []

    def box(a, b, z0, z1, mat, thickness=t):
        mid = origin + along * (a + b) / 2 - normal * (t / 2)
        size_along = b - a
        if abs(along[0]) > 0.5:
            size = [size_along, thickness, z1 - z0]
        else:
            size = [thickness, size_along, z1 - z0]
        parts.append((*box_mesh(np.array([mid[0], mid[1], (z0 + z1) / 2]), np.array(size)), mat))

    for k in range(0, len(cuts), 2):
        a, b = cuts[k], cuts[k + 1]
        if b > a:
            box(a, b, 0.0, height, material)
    for o in own:
        if o.z0_m > 0:
            box(o.start_m, o.stop_m, 0.0, o.z0_m, material)
        if o.z1_m < height:
            box(o.start_m, o.stop_m, o.z1_m, height, material)
        if o.kind == "window":
            box(o.start_m, o.stop_m, o.z0_m, o.z1_m, "glass", thickness=0.01)
    return parts


def _quad_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex quads [4, 2]."""
    for quad in (a, b):
        for k in range(4):
            edge = quad[(k + 1) % 4] - quad[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() or pb.max() <= pa.min():
                return False
    return True


def _rect(cx, cy, hx, hy):
    return np.array(
        [[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]]
    )


MIN_WALKABLE_SHARE = 0.15
"""Least share of the floor the walkable region must cover."""
MIN_VIEW_AREA_M2 = 1.0
"""Least walkable area [m^2] at 1 m or more in front of the radar."""


def _walkable_ok(size_xy, footprints, door_point: np.ndarray) -> bool:
    """One connected walkable region that reaches the door, covers ``MIN_WALKABLE_SHARE`` of the
    floor and ``MIN_VIEW_AREA_M2`` in front of the radar."""
    grid = floor_grid(size_xy, list(footprints))
    main = grid.components() == 1
    if not main.any() or main.sum() * CELL_M**2 < MIN_WALKABLE_SHARE * size_xy[0] * size_xy[1]:
        return False
    if not main[grid.cell(door_point)]:
        return False
    rows_ahead = (np.arange(main.shape[1]) + 0.5) * CELL_M >= 1.0
    return main[:, rows_ahead].sum() * CELL_M**2 >= MIN_VIEW_AREA_M2


def _place_furniture(spec, rng, width, depth, keepout, door_point) -> list[Furniture] | None:
    """One furniture layout, or None when a required piece found no place."""
    placed: list[Furniture] = []
    footprints: list[np.ndarray] = []
    for fkind, lo, hi in spec.furniture:
        count = int(rng.integers(lo, hi + 1))
        fk = KINDS[fkind]
        for _ in range(count):
            for _attempt in range(60):
                size = tuple(float(np.round(rng.uniform(*r), 2)) for r in fk.size_range)
                if fkind == "chair" and any(f.kind in ("table", "desk") for f in placed):
                    host = [f for f in placed if f.kind in ("table", "desk")]
                    t = host[int(rng.integers(len(host)))]
                    side = int(rng.integers(4)) if t.kind == "table" else 0
                    yaw = t.yaw + side * np.pi / 2
                    half = (t.size[1] if side % 2 == 0 else t.size[0]) / 2
                    # Chairs stand pulled out from the table, so people can sit on them.
                    reach = half + size[1] / 2 + 0.08 + float(rng.uniform(*CHAIR_PULL_M))
                    front = np.array([-np.sin(yaw), np.cos(yaw)])
                    center = np.asarray(t.center_xy) + front * reach
                    yaw = yaw + np.pi  # the chair faces the table
                elif fk.against_wall:
                    wall = int(rng.integers(4))
                    o, along, normal, length = _wall_frame(wall, width, depth)
                    if length < size[0] + 0.2:
                        continue
                    pos = rng.uniform(size[0] / 2 + 0.05, length - size[0] / 2 - 0.05)
                    center = o + along * pos + normal * (size[1] / 2 + 0.02)
                    yaw = WALL_YAW[wall]
                else:
                    yaw = float(rng.integers(4)) * np.pi / 2
                    center = rng.uniform([0.6, 0.6], [width - 0.6, depth - 0.6])
                item = Furniture(fkind, (float(center[0]), float(center[1])), size, float(yaw))
                quad = item.footprint_corners()
                if (
                    (quad < -1e-6).any()
                    or (quad[:, 0] > width + 1e-6).any()
                    or (quad[:, 1] > depth + 1e-6).any()
                ):
                    continue
                grown = item.footprint_corners(0.05)
                if any(_quad_overlap(grown, q) for q in footprints + keepout):
                    continue
                trial = [f.footprint_corners(BODY_RADIUS_M) for f in [*placed, item]]
                if not _walkable_ok((width, depth), trial, door_point):
                    continue
                placed.append(item)
                footprints.append(quad)
                break
        if len([f for f in placed if f.kind == fkind]) < lo:
            return None
    return placed


def generate_room(name: str, kind: str, seed: int, through_wall: bool = False) -> Room:
    """A furnished room of type ``kind``.

    Args:
      name: room id.
      kind: one of ``ROOM_KINDS``.
      seed: layout seed; the same arguments give the same room.
      through_wall: put the radar 0.3-1.0 m behind wall 0, in the adjacent room, facing through it.

    Raises:
      InputError: unknown room kind.
    """
    if kind not in ROOM_KINDS:
        raise InputError(f"unknown room kind {kind!r}; choose one of: {', '.join(ROOM_KINDS)}")
    spec = ROOM_KINDS[kind]
    rng = np.random.default_rng([int(seed), 31337])
    width = float(np.round(rng.uniform(*spec.width_range_m), 2))
    depth = float(np.round(rng.uniform(*spec.depth_range_m), 2))
    height = float(np.round(rng.uniform(*ROOM_HEIGHT_RANGE_M), 2))
    wall_material = str(rng.choice(WALL_MATERIALS, p=WALL_MATERIAL_WEIGHTS))
    for _layout in range(MAX_LAYOUTS):
        radar_x = float(width / 2 + rng.uniform(-0.2, 0.2) * width)
        radar_z = float(np.round(rng.uniform(1.0, 1.5), 2))

        openings: list[Opening] = []
        door_wall = int(rng.choice([1, 2, 3]))
        _, _, _, door_len = _wall_frame(door_wall, width, depth)
        door_start = float(rng.uniform(0.3, door_len - 0.3 - DOOR_WIDTH_M))
        openings.append(
            Opening("door", door_wall, door_start, door_start + DOOR_WIDTH_M, 0.0, DOOR_HEIGHT_M)
        )
        for _ in range(int(rng.integers(0, 3))):
            wall = int(rng.choice([1, 2, 3]))
            _, _, _, length = _wall_frame(wall, width, depth)
            w = float(rng.uniform(0.8, min(1.6, length - 0.8)))
            start = float(rng.uniform(0.4, length - 0.4 - w))
            clash = any(
                o.wall == wall and start < o.stop_m + 0.3 and o.start_m < start + w + 0.3
                for o in openings
            )
            if not clash:
                openings.append(
                    Opening(
                        "window",
                        wall,
                        start,
                        start + w,
                        float(rng.uniform(0.8, 1.0)),
                        float(min(height - 0.25, rng.uniform(2.0, 2.2))),
                    )
                )

        # Keep-out zones: in front of the door and of the radar.
        o_door, along, normal, _ = _wall_frame(door_wall, width, depth)
        door_mid = o_door + along * (door_start + DOOR_WIDTH_M / 2)
        door_in = door_mid + normal * 0.5
        keepout = [
            _rect(*(door_mid + normal * 0.5), *(np.abs(along) * 0.6 + np.abs(normal) * 0.5)),
            _rect(radar_x, RADAR_KEEPOUT_M / 2, 0.6, RADAR_KEEPOUT_M / 2),
        ]
        placed = _place_furniture(spec, rng, width, depth, keepout, door_in)
        if placed is not None:
            break
    else:
        raise AssertionError(f"no layout of {kind} {width} x {depth} m fits its required furniture")

    t = WALL_THICKNESS_M
    parts = [
        (*box_mesh([width / 2, depth / 2, -t / 2], [width + 2 * t, depth + 2 * t, t]), "concrete"),
        (
            *box_mesh([width / 2, depth / 2, height + t / 2], [width + 2 * t, depth + 2 * t, t]),
            "drywall",
        ),
    ]
    for wall in range(4):
        parts += _wall_boxes(wall, width, depth, height, openings, wall_material)
    for f in placed:
        parts += place_parts(f.kind, f.size, f.center_xy, f.yaw)
    radar_y = -(t + float(rng.uniform(0.3, 1.0))) if through_wall else 0.02
    return Room(
        name=name,
        kind=kind,
        size=(width, depth, height),
        furniture=tuple(placed),
        mesh=merge_parts(parts),
        radar=RadarMount(position=np.array([radar_x, radar_y, radar_z]), rotation=np.eye(3)),
        wall_material=wall_material,
        openings=tuple(openings),
        through_wall=through_wall,
    )
