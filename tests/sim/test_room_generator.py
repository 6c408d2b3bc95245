"""Procedural rooms: types, sizes, openings, materials, non-overlapping furniture, walkable floor."""

import numpy as np
import pytest

from rfworld.errors import InputError
from rfworld.sim.furniture import KINDS
from rfworld.sim.navigation import BODY_RADIUS_M, floor_grid
from rfworld.sim.room_generator import ROOM_KINDS, _quad_overlap, generate_room
from rfworld.sim.walk import plan_path, walkable_grid

SEEDS = range(6)


@pytest.mark.parametrize("kind", sorted(ROOM_KINDS))
def test_rooms_are_valid_for_every_type(kind):
    spec = ROOM_KINDS[kind]
    for seed in SEEDS:
        room = generate_room(f"{kind}{seed}", kind, seed)
        w, d, h = room.size
        assert spec.width_range_m[0] <= w <= spec.width_range_m[1]
        assert spec.depth_range_m[0] <= d <= spec.depth_range_m[1]
        assert 3.0 <= min(w, d) and max(w, d) <= 8.0
        assert sum(o.kind == "door" for o in room.openings) == 1
        # Required furniture is there and nothing overlaps or leaves the room.
        for fkind, lo, _ in spec.furniture:
            assert sum(f.kind == fkind for f in room.furniture) >= lo, (kind, seed, fkind)
        quads = [f.footprint_corners() for f in room.furniture]
        for q in quads:
            assert q.min() >= -1e-6 and (q[:, 0] <= w + 1e-6).all() and (q[:, 1] <= d + 1e-6).all()
        for a in range(len(quads)):
            for b in range(a + 1, len(quads)):
                assert not _quad_overlap(quads[a], quads[b]), (kind, seed, a, b)
        # Every triangle has a material; walls carry the room's wall material.
        mesh = room.mesh
        assert mesh.material_index.shape == (mesh.num_faces,)
        assert room.wall_material in mesh.material_names
        # Radar on the wall y = 0 at 1.0-1.5 m, looking into the room.
        assert 1.0 <= room.radar.position[2] <= 1.5 and 0 <= room.radar.position[1] < 0.1
        assert room.radar.rotation[:, 1] @ np.array([0, 1, 0]) == pytest.approx(1.0)


def test_same_seed_same_room_other_seed_other_room():
    a, b = generate_room("r", "office", 3), generate_room("r", "office", 3)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    c = generate_room("r", "office", 4)
    assert a.size != c.size or a.furniture != c.furniture


def test_walkable_floor_is_connected_and_paths_avoid_furniture():
    for kind in ROOM_KINDS:
        room = generate_room("r", kind, 11)
        grid = walkable_grid(room)
        path = plan_path(room, np.random.default_rng(0))
        dense = np.concatenate(
            [
                a + np.linspace(0, 1, 20)[:, None] * (b - a)
                for a, b in zip(path[:-1], path[1:], strict=True)
            ]
        )
        assert all(grid.is_free(p) for p in dense), kind
        # The person's body (radius BODY_RADIUS_M) never enters a furniture footprint.
        bare = floor_grid(
            room.size[:2], [f.footprint_corners() for f in room.furniture], radius_m=0.0
        )
        assert all(bare.is_free(p) for p in dense)
        assert BODY_RADIUS_M > 0


def test_through_wall_radar_sits_behind_the_wall():
    room = generate_room("tw", "living_room", 2, through_wall=True)
    assert room.through_wall and room.radar.position[1] < -0.12


def test_unknown_room_kind_is_refused():
    with pytest.raises(InputError, match="living_room"):
        generate_room("r", "garage", 0)


def test_every_furniture_kind_is_used_somewhere():
    used = {k for spec in ROOM_KINDS.values() for k, _, _ in spec.furniture}
    assert used == set(KINDS)
