"""Penetration depths from kinematics and collision alone equal those of MuJoCo's whole forward
pass (the contacts ``mj_forward`` finds), for a body in furniture and for two bodies."""

from __future__ import annotations

import mujoco
import numpy as np

from rfworld.sim.humanoid import Humanoid
from rfworld.sim.plausibility import BodyContacts, FurnitureContacts
from rfworld.sim.room import Furniture, Room, shoebox_room


def _forward_deepest(model, data, counted) -> float:
    """The reference: ``mj_forward``, then every contact looked at one by one."""
    mujoco.mj_forward(model, data)
    deepest = 0.0
    for c in data.contact[: data.ncon]:
        if counted(c.geom1, c.geom2) and -c.dist > deepest:
            deepest = float(-c.dist)
    return deepest


def _poses(body: Humanoid, rng, count: int) -> list[np.ndarray]:
    out = []
    for _ in range(count):
        body.pose(rng.uniform([1.0, 2.0], [3.0, 4.0]), rng.uniform(-np.pi, np.pi), {})
        q = body.data.qpos.copy()
        q[2] += rng.uniform(-0.4, 0.2)
        out.append(q)
    return out


def test_furniture_depths_equal_the_forward_pass():
    base = shoebox_room("p", (5.0, 6.0, 2.7))
    furniture = (Furniture("cabinet", (2.0, 3.0), (1.0, 0.5, 1.0), 0.0),
                 Furniture("table", (2.4, 2.4), (0.8, 0.8, 0.75), 0.3))  # fmt: skip
    room = Room(base.name, base.kind, base.size, furniture, base.mesh, base.radar)
    contacts = FurnitureContacts(Humanoid(1.75), room)
    rng = np.random.default_rng(0)
    fur = contacts._furniture
    depths = []
    for q in _poses(Humanoid(1.75), rng, 60):
        got = contacts.depth_m(q)
        contacts.data.qpos[:] = q
        want = _forward_deepest(contacts.model, contacts.data, lambda a, b: fur[a] != fur[b])
        assert got == want
        depths.append(got)
    assert sum(d > 0 for d in depths) >= 10 and sum(d == 0 for d in depths) >= 5


def test_body_depths_equal_the_forward_pass():
    bodies = [Humanoid(1.75), Humanoid(1.6)]
    contacts = BodyContacts(bodies)
    rng = np.random.default_rng(1)
    owner = contacts.owner
    hits = 0
    for qa, qb in zip(_poses(bodies[0], rng, 40), _poses(bodies[1], rng, 40), strict=True):
        for person in (None, 0, 1):
            got = contacts.depth_m([qa, qb], person=person)
            contacts.data.qpos[:] = np.concatenate([qa, qb])

            def counted(a, b, person=person):
                pair = owner[a] != owner[b]
                return pair and (person is None or person in (owner[a], owner[b]))

            assert got == _forward_deepest(contacts.model, contacts.data, counted)
            hits += got > 0
    assert hits >= 10
