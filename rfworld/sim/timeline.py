"""Episodes of everyday activity: a seeded timeline of actions linked by collision-free walks,
using the room's seats where an action needs one."""

from __future__ import annotations

import dataclasses
import functools
import types

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.episode import Episode, episode_of, hash_seed
from rfworld.sim.furniture import KINDS, SEAT_HEIGHT_M
from rfworld.sim.identity import Identity
from rfworld.sim.motions import (
    ACTIONS,
    PARTNER_DISTANCE_M,
    ActionParams,
    lap_hands,
    sit_flexion_for,
    smooth,
)
from rfworld.sim.navigation import FloorGrid
from rfworld.sim.performer import Performer
from rfworld.sim.plausibility import BodyContacts, FurnitureContacts
from rfworld.sim.room import Furniture, Room
from rfworld.sim.walk import JOG, TURN_RATE_RAD_PER_S, WALK, walkable_grid

TIMELINE_VERSION = 2
"""Changes whenever the same seed gives other timelines; a corpus records it and resumes only
with the version it was begun with (1: before the activity deck, the lead-in and the falls'
rate)."""

IN_PLACE = tuple(a for a, spec in ACTIONS.items() if spec.needs is None)
"""Actions done wherever the person stands."""

VISITS = {"seat": 16, "bed": 24, "jog": 3}
"""Activities beside the in-place actions that a timeline's deck holds, with how many times a
round: going to sit on a seat (``sit_down``, ``sit``, ``stand_up``), to lie on a bed
(``lie_down``, ``lie``, ``get_up``) and a jog along a long clear way. More than once, since
only some people have a seat (about one in five of a corpus's people) or a bed (one in ten) in
reach, and the time for the visit or a way long enough to jog (``benchmarks/action_mix.py``
measures the mix that results)."""

WALK_PROBABILITY = 0.4
"""Chance that the next step of a timeline is a walk to a new spot; otherwise it is the next
activity of the person's deck: the in-place actions and ``VISITS``, each once a round in a
seeded shuffled order (those out of reach or out of time skipped), so every class comes in
like numbers of instances whatever the sequences' length."""

FALL_PROBABILITY = 0.5
"""Most chance that a timeline ends with a fall, when at most ``FALL_WINDOW_S`` remain."""

LEAD_IN_S = 4.0
"""Most time [s] each timeline runs before the episode begins, then cut off (``LEAD_IN_SHARE``
of the episode where that is less): an episode opens on people already at what they do rather
than all standing still, and a visit begun before it (to a seat or a bed) ends inside it, so
short episodes hold ``stand_up`` and ``get_up`` too."""

LEAD_IN_SHARE = 0.4
"""The lead-in's most share of the episode's length (simulating it costs as much as the
episode's own frames: a 10 s episode runs 14 s)."""

FALLS_PER_MINUTE = 1.0
"""Falls a minute of timeline up to ``FALL_PROBABILITY`` a timeline: about as often as each
activity of the deck comes, so that short sequences are not mostly falls."""

FALL_WINDOW_S = (2.0, 4.0)
"""A fall ends the timeline: it starts when this much time [s] is left (a drawn value in range)."""

STEP_TO_SEAT_S = 0.6
"""Shortest time [s] of the shuffle that lines a person up at a seat or a partner."""

STEP_SPEED_MPS = 0.4
"""Speed [m/s] of that shuffle when the walk ended farther away."""


@dataclasses.dataclass(frozen=True)
class SeatSpot:
    """How one person sits on one seat.

    Attributes:
      pelvis_xy: (2,) where the pelvis comes to rest [m].
      heading: sitting facing direction [rad] (the seat's front).
      sit_flexion: hip and knee flexion when seated [rad].
      stand_xy: (2,) where the pelvis is, standing, before sitting down [m] (the feet stay put).
    """

    pelvis_xy: np.ndarray
    heading: float
    sit_flexion: float
    stand_xy: np.ndarray


SEAT_CLEARANCE_M = 0.015
"""Deepest penetration [m] of the seated body into its seat (MuJoCo contacts) a spot may have."""

SEAT_EDGE_M = 0.08
"""Least distance [m] from the pelvis to the seat's front edge."""


def sitting_spot(p: Performer, seat: Furniture) -> SeatSpot | None:
    """Where on ``seat`` this person sits: as far back as the thighs rest on the seat without
    sinking into it (people with short legs perch near the front edge); None if nowhere."""
    flexion = sit_flexion(p, seat)
    forward = _perch_m(p.identity, p.fps, seat.kind, tuple(seat.size), flexion)
    if forward is None:
        return None
    pelvis = np.asarray(seat.center_xy) + seat.front * forward
    offset = _sit_offset_m(p, ActionParams(sit_flexion=flexion))
    heading = float(np.arctan2(seat.front[1], seat.front[0]))
    return SeatSpot(pelvis, heading, flexion, pelvis + seat.front * offset)


@functools.lru_cache(maxsize=1024)
def _perch_m(
    identity: Identity, fps: float, kind: str, size: tuple, flexion: float, side: bool = False
) -> float | None:
    # The seated pose tried from the back of the seat forward, against the seat alone; ``side``
    # sits on the piece's local +x side (a bed's edge) instead of its front.
    seat = Furniture(kind, (0.0, 0.0), size, np.pi / 2 if side else 0.0)
    reach = (size[0] if side else size[1]) / 2 - SEAT_EDGE_M
    probe = Performer(identity, fps, np.zeros(2), float(np.pi / 2))
    contacts = FurnitureContacts(probe.body, types.SimpleNamespace(furniture=(seat,)))
    seated = ACTIONS["sit"].motion(0.0, ActionParams(sit_flexion=flexion), 1.0).joints
    back = 0.1 if kind == "sofa" else 0.0
    for forward in np.arange(back, reach + 1e-9, 0.02):
        probe.frame("sit", seated, root_xy=np.array([0.0, forward]), lock_feet=False)
        if contacts.depth_m(probe.qpos[-1]) <= SEAT_CLEARANCE_M:
            return float(forward)
    return None


def _sit_offset_m(performer: Performer, params: ActionParams) -> float:
    """How far [m] the pelvis moves back while sitting down with the feet planted (rehearsed)."""
    return _rehearsed_sit_offset_m(performer.identity, performer.fps, params)


@functools.lru_cache(maxsize=256)
def _rehearsed_sit_offset_m(identity: Identity, fps: float, params: ActionParams) -> float:
    # Seat and bed checks ask this for every seat and person; one rehearsal (a body build and
    # ~50 poses) serves them all.
    probe = Performer(identity, fps, np.zeros(2), 0.0)
    probe.act("sit_down", params, 10_000)
    return float(-probe.root[0])


def sit_flexion(p: Performer, seat: Furniture, height_m: float | None = None) -> float:
    """Hip and knee flexion [rad] that puts this person's hips a thigh radius over ``seat``
    (or a surface ``height_m`` high)."""
    kp = p.body.pose(np.zeros(2), 0.0, {}).keypoints
    thigh = float(np.linalg.norm(kp[11] - kp[12]))
    shank = float(np.linalg.norm(kp[12] - kp[13]))
    # The thighs rest on the seat: the hip joints sit one thigh radius (plus 1 cm) above it.
    model = p.body.model
    radius = max(float(model.geom_size[model.geom(g).id][0]) for g in ("lfemur_upper", "lfemur"))
    # Capped so the hips stay within 10 cm of the seat height (the acceptance bound).
    above = min(radius + 0.01, 0.095)
    height = SEAT_HEIGHT_M[seat.kind] if height_m is None else height_m
    return sit_flexion_for(height, thigh, shank, float(kp[13, 2]), above)


JOG_MIN_M = 2.0
"""Shortest path [m] worth jogging."""

JOG_TRIES = 24
"""Goals drawn for a jog before giving up: the first whose way is ``JOG_MIN_M`` long and keeps
``JOG_CLEARANCE_M`` is jogged."""

JOG_CLEARANCE_M = 0.35
"""Least clearance [m] from walls and furniture along a path that is jogged (a jogger's path
tracking is looser and the limbs swing wider; a jog that still touches furniture is undone by
the timeline's guard)."""


def _way(p: Performer, grid: FloorGrid, goal: np.ndarray) -> np.ndarray | None:
    """The path [K, 2] [m] from the current position to the free cell nearest ``goal``, or None
    where there is none or the person is already there."""
    path = grid.shortest_path(_nearest_free(grid, p.root), _nearest_free(grid, goal))
    if path is None or len(path) < 2 or np.linalg.norm(path[-1] - path[0]) <= 0.2:
        return None
    return path


def _path_length_m(path: np.ndarray | None) -> float:
    return 0.0 if path is None else float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def _walk_along(p: Performer, path: np.ndarray | None, budget: int) -> None:
    """Walks ``path`` (a :func:`_way`; None: stays)."""
    if path is not None:
        p.walk(path, budget - p.num_frames, WALK)


def _walk_to(p: Performer, grid: FloorGrid, goal: np.ndarray, budget: int) -> None:
    """Walks from the current position to the free cell nearest ``goal`` (if it is not here)."""
    _walk_along(p, _way(p, grid, goal), budget)


def _jog(p: Performer, grid: FloorGrid, room: Room, rng: np.random.Generator, budget: int) -> None:
    """Jogs to the first of ``JOG_TRIES`` drawn free cells whose way is at least ``JOG_MIN_M``
    long and keeps ``JOG_CLEARANCE_M`` from walls and furniture (a jogger's path tracking is
    looser); nothing where none is."""
    ii, jj = np.nonzero(grid.free)
    for k in rng.integers(len(ii), size=JOG_TRIES):
        path = _way(p, grid, grid.center(ii[k], jj[k]))
        if _path_length_m(path) >= JOG_MIN_M and _clearance_m(path, room) >= JOG_CLEARANCE_M:
            p.walk(path, budget - p.num_frames, JOG)
            return


def _time_for_visit(p: Performer, path: np.ndarray | None, budget: int, moves: int) -> bool:
    """Whether the walk along ``path`` (about: its length at 80 % of the person's preferred
    speed, and the shuffle at its end), ``moves`` frames and ``HOLD_MIN_S`` of sitting or lying
    fit before ``budget``."""
    walk_s = _path_length_m(path) / (0.8 * p.identity.walk_speed_mps) + STEP_TO_SEAT_S
    return budget - p.num_frames - int(round(walk_s * p.fps)) - moves >= _hold_frames(p)


def _hold_frames(p: Performer) -> int:
    return int(round(HOLD_MIN_S * p.fps))


def _move_frames(p: Performer, params: ActionParams, *names: str) -> int:
    """Frames of the in-place moves ``names`` at ``params``' speed (as ``Performer.act``)."""
    return sum(max(2, int(round(ACTIONS[a].duration_s / params.speed * p.fps))) for a in names)


def _clearance_m(path: np.ndarray, room: Room) -> float:
    """Least distance [m] from the path (sampled every 5 cm) to a wall or a furniture footprint."""
    seg = [
        a + np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / 0.05)))[:, None] * (b - a)
        for a, b in zip(path[:-1], path[1:], strict=True)
    ]
    pts = np.concatenate(seg)
    w, d, _ = room.size
    clear = np.minimum.reduce([pts[:, 0], w - pts[:, 0], pts[:, 1], d - pts[:, 1]])
    for f in room.furniture:
        q = f.footprint_corners()
        lo, hi = (
            q.min(0),
            q.max(0),
        )  # furniture yaws are multiples of 90 deg: boxes are axis-aligned
        gap = np.maximum(np.maximum(lo - pts, pts - hi), 0.0)
        clear = np.minimum(clear, np.linalg.norm(gap, axis=1))
    return float(clear.min())


APPROACH_CLEARANCE_M = 0.15
"""Clearance [m] from other furniture of the spot where a person stands to sit down."""


def _usable_seat(p: Performer, room: Room, zone: FloorGrid, seat: Furniture) -> bool:
    """A seat this person can sit on: where they stand to sit down is inside the room, clear of
    every other piece of furniture, and next to their own walkable zone (a chair tucked under a
    table is not: pulling chairs out is not modelled)."""
    if KINDS[seat.kind].surface != "seat":
        return False
    spot = sitting_spot(p, seat)
    if spot is None:
        return False
    stand_at = spot.stand_xy
    w, d, _ = room.size
    if not (0.3 <= stand_at[0] <= w - 0.3 and 0.3 <= stand_at[1] <= d - 0.3):
        return False
    for other in room.furniture:
        if other is seat:
            continue
        q = other.footprint_corners(APPROACH_CLEARANCE_M)
        lo, hi = q.min(0), q.max(0)
        if (lo <= stand_at).all() and (stand_at <= hi).all():
            return False
    return np.linalg.norm(_nearest_free(zone, stand_at) - stand_at) <= 0.6


LIE_S = (3.0, 8.0)
"""Time [s] spent lying, drawn in this range (less where the timeline has less left)."""

HOLD_MIN_S = 1.0
"""Least time [s] sitting or lying for which a visit to a seat or a bed is begun: a visit the
timeline has no time for is skipped, so none is cut off before its ``stand_up`` or
``get_up``."""

SIT_S = (2.0, 5.0)
"""Time [s] spent sitting, drawn in this range (less where the timeline has less left)."""

LIE_TRANSITION_S = 1.6
"""Time [s] to swing the legs onto the bed and lie back (and the reverse)."""


def _bed_side(p: Performer, room: Room, zone: FloorGrid, bed: Furniture):
    """(where to stand, edge-sitting pelvis xy, facing [rad], sit flexion) beside a free side of
    ``bed``, or None."""
    side = np.array([np.cos(bed.yaw), np.sin(bed.yaw)])  # the bed's local +x
    height = bed.size[2]
    flex = sit_flexion(p, bed, height + EDGE_SIT_RAISE_M)
    offset = _sit_offset_m(p, ActionParams(sit_flexion=flex))
    inward = _perch_m(p.identity, p.fps, bed.kind, tuple(bed.size), flex, side=True)
    if inward is None:
        return None
    w, d, _ = room.size
    for sd in (side, -side):  # a bed is symmetric about its long axis
        edge = np.asarray(bed.center_xy) + sd * inward
        stand_at = edge + sd * offset
        if not (0.3 <= stand_at[0] <= w - 0.3 and 0.3 <= stand_at[1] <= d - 0.3):
            continue
        blocked = False
        for other in room.furniture:
            if other is bed:
                continue
            q = other.footprint_corners(APPROACH_CLEARANCE_M)
            if (q.min(0) <= stand_at).all() and (stand_at <= q.max(0)).all():
                blocked = True
        if not blocked and np.linalg.norm(_nearest_free(zone, stand_at) - stand_at) <= 0.6:
            return stand_at, edge, float(np.arctan2(sd[1], sd[0])), flex
    return None


EDGE_SIT_RAISE_M = 0.015
"""Extra hip height [m] when sitting on a bed's edge (a mattress is thicker at the edge than a seat
cushion's top suggests)."""

EDGE_LIFT_M = 0.025
"""How far [m] the pelvis rises off the bed's edge while the legs swing up (thighs level)."""


def _lie_on(
    p: Performer, grid: FloorGrid, room: Room, bed: Furniture, rng, budget: int, last: bool
) -> None:
    """Walks to the bed, sits on its edge, swings the legs up and lies back (``lie_down``), lies
    still (``lie``) and gets up the same way back (``get_up``), where the timeline has the time
    for ``HOLD_MIN_S`` of lying before ``budget`` (otherwise nothing); with ``last`` (``budget``
    ends the timeline) the person may lie on to the end instead of getting up."""
    found = _bed_side(p, room, grid, bed)
    if found is None:
        return
    stand_at, edge, facing, flex = found
    params = ActionParams(sit_flexion=flex)
    # Lying down is only begun with the time to get up again before ``budget`` (unless it ends
    # the timeline): cut short, the person would be left lying (pitched, off the floor) where
    # the next step expects them up.
    n = int(round(LIE_TRANSITION_S * p.fps))
    moves = _move_frames(p, params, "sit_down", "stand_up") + 2 * n
    down = _move_frames(p, params, "sit_down") + n
    hold = _hold_frames(p)
    path = _way(p, grid, stand_at)
    if not _time_for_visit(p, path, budget, down if last else moves):
        return
    _walk_along(p, path, budget)
    _step_to(p, stand_at, facing, "lie_down", budget)
    room_for = budget - p.num_frames - moves
    if room_for < hold and not (last and budget - p.num_frames - down >= hold):
        return
    lie_frames = int(rng.uniform(*LIE_S) * p.fps)
    if room_for >= hold:
        lie_frames = min(lie_frames, room_for)
    p.act("sit_down", params, budget - p.num_frames, label="lie_down")
    lying_heading = float(np.arctan2(bed.front[1], bed.front[0]))  # head toward the headboard
    turn = float(np.angle(np.exp(1j * (lying_heading - facing))))
    model = p.body.model
    pelvis_r = float(model.geom_size[model.geom("root_geom").id][0])
    seated = (p.root.copy(), float(p.qpos[-1][2]))
    # Upright, the hip joints sit this far [m] below the root; lying, level with it.
    hip_drop = seated[1] - float(p.keypoints[-1][[8, 11], 2].mean())
    lying = (np.asarray(bed.center_xy) + bed.front * 0.1, bed.size[2] + pelvis_r + 0.01)

    def pose(
        label: str, hip: float, knee: float, turn_w: float, back_w: float, lift: float
    ) -> None:
        # Seated on the edge (back_w = 0) to lying (back_w = 1), turned toward the headboard by
        # turn_w; hip and knee flexion [rad] of both legs.
        xy = seated[0] + back_w * (lying[0] - seated[0])
        # The hip joints' height is interpolated, so the level thighs never dip.
        hips_z = seated[1] - hip_drop + back_w * (lying[1] - seated[1] + hip_drop)
        z = hips_z + hip_drop * np.cos(np.pi / 2 * back_w) + lift
        joints = lap_hands(1.0) | {
            "lfemurrx": -hip,
            "rfemurrx": -hip,
            "ltibiarx": knee + 0.05,
            "rtibiarx": knee + 0.05,
        }
        heading = facing + turn_w * turn
        pitch = -np.pi / 2 * back_w
        p.frame(label, joints, root_xy=xy, heading=heading, lock_feet=False, pitch=pitch, root_z=z)

    def swing(w: float, label: str) -> None:
        # The legs straighten out in front (still off the bed's side), then swing over the
        # mattress at hip height as the body turns; then the trunk lies back, legs kept level.
        if w < 0.5:
            v = smooth(2 * w)
            hip = flex + v * (np.pi / 2 - flex)
            pose(label, hip, flex * (1 - v), 0.0, 0.0, EDGE_LIFT_M * v)
        elif w < 0.75:
            pose(label, np.pi / 2, 0.0, smooth(4 * w - 2), 0.0, EDGE_LIFT_M)
        else:
            v = smooth(4 * w - 3)
            pose(label, np.pi / 2 * (1 - v), 0.0, 1.0, v, EDGE_LIFT_M * (1 - v))

    for i in range(1, n + 1):
        if p.num_frames >= budget:
            return
        swing(i / n, "lie_down")
    for _ in range(lie_frames):
        if p.num_frames >= budget:  # the timeline ends with the person lying
            return
        swing(1.0, "lie")
    for i in range(n - 1, -1, -1):
        if p.num_frames >= budget:
            return
        swing(i / n, "get_up")
    p.act("stand_up", params, budget - p.num_frames, label="get_up")


def _step_to(p: Performer, where: np.ndarray, heading: float, label: str, budget: int) -> None:
    """A short shuffle (``STEP_TO_SEAT_S``) that moves the pelvis to ``where`` and turns it to
    ``heading``; the feet slide (it bridges the last few decimetres of a walk)."""
    start, h0 = p.root.copy(), p.heading
    turn = float(np.angle(np.exp(1j * (heading - h0))))
    # Smoothstep peaks at 1.5 times its mean rate: the turn stays under TURN_RATE_RAD_PER_S.
    seconds = max(
        STEP_TO_SEAT_S,
        float(np.linalg.norm(where - start)) / STEP_SPEED_MPS,
        1.5 * abs(turn) / TURN_RATE_RAD_PER_S,
    )
    n = int(round(seconds * p.fps))
    for i in range(1, n + 1):
        if p.num_frames >= budget:
            return
        w = smooth(i / n)
        p.frame(
            label, {}, root_xy=start + w * (where - start), heading=h0 + w * turn, lock_feet=False
        )


def _sit_on(
    p: Performer,
    grid: FloorGrid,
    seat: Furniture,
    rng: np.random.Generator,
    budget: int,
    last: bool,
) -> None:
    """Walks to ``seat``, sits down, sits and stands up again, where the timeline has the time
    for ``HOLD_MIN_S`` of sitting before ``budget`` (otherwise nothing); with ``last``
    (``budget`` ends the timeline) the person may sit on to the end instead of standing up."""
    spot = sitting_spot(p, seat)
    params = dataclasses.replace(ActionParams.draw(rng), sit_flexion=spot.sit_flexion)
    stand_at, heading = spot.stand_xy, spot.heading
    moves = _move_frames(p, params, "sit_down", "stand_up")
    down = _move_frames(p, params, "sit_down")
    path = _way(p, grid, stand_at)
    if not _time_for_visit(p, path, budget, down if last else moves):
        return
    _walk_along(p, path, budget)
    # A short step (feet shuffle) lines the pelvis up and turns the back to the seat.
    _step_to(p, stand_at, heading, "sit_down", budget)
    if p.num_frames >= budget:
        return
    room_for = budget - p.num_frames - (down if last else moves)
    sit_s = min(float(rng.uniform(*SIT_S)), max(room_for, 2) / p.fps)
    p.act("sit_down", params, budget - p.num_frames)
    p.act("sit", params, budget - p.num_frames, duration_s=sit_s)
    p.act("stand_up", params, budget - p.num_frames)


def _nearest_free(grid, xy: np.ndarray) -> np.ndarray:
    ii, jj = np.nonzero(grid.components() == 1)
    centers = (np.stack([ii, jj], 1) + 0.5) * grid.cell_m
    return centers[int(np.argmin(np.linalg.norm(centers - xy, axis=1)))]


MAX_PEOPLE = 3
"""People an episode can hold."""

ZONE_BUFFER_M = 0.6
"""Gap [m] kept between the floor zones of different people (each walks only in their own)."""


def _zones(grid: FloorGrid, count: int, rng: np.random.Generator) -> list[FloorGrid]:
    """Splits the walkable region into ``count`` zones ``ZONE_BUFFER_M`` apart (nearest of
    ``count`` far-apart seeds, farthest-point sampling), each its own largest connected part."""
    main = grid.components() == 1
    cells = np.argwhere(main)
    centers = (cells + 0.5) * grid.cell_m
    seeds = [centers[int(rng.integers(len(centers)))]]
    while len(seeds) < count:
        d = np.min([np.linalg.norm(centers - q, axis=1) for q in seeds], axis=0)
        seeds.append(centers[int(np.argmax(d))])
    dist = np.stack([np.linalg.norm(centers - q, axis=1) for q in seeds], 1)  # [cells, count]
    owner = np.argmin(dist, axis=1)
    zones = []
    for k in range(count):
        own = dist[:, k]
        others = np.min(np.delete(dist, k, axis=1), axis=1) if count > 1 else np.inf
        # Keep cells nearer to this seed than to any other by at least the buffer (in distance).
        keep = (owner == k) & (others - own >= ZONE_BUFFER_M)
        free = np.zeros_like(main)
        free[cells[keep, 0], cells[keep, 1]] = True
        zone = FloorGrid(free, grid.cell_m)
        zones.append(FloorGrid(zone.components() == 1, grid.cell_m))
    return zones


HANDSHAKE_WRIST_GAP_M = 0.04
"""Gap [m] between two people's right wrists while shaking hands (palms clasped, a hand length
of about 18 cm each)."""


def _partner_distance_m(a: Identity, b: Identity, fps: float) -> float:
    """Pelvis distance [m] at which two people's outstretched right hands meet: the sum of how far
    forward of the pelvis each one's right wrist reaches at the peak of shaking hands (rehearsed):
    then ``HANDSHAKE_WRIST_GAP_M`` apart so each hand reaches the other wrist without sinking into it."""
    reach = []
    for who in (a, b):
        probe = Performer(who, fps, np.zeros(2), 0.0)
        probe.act("shake_hands", ActionParams(), 10_000)
        reach.append(max(float(kp[4, 0]) for kp in probe.keypoints))
    return max(0.6, sum(reach) + HANDSHAKE_WRIST_GAP_M)


def _meeting_points(
    a: FloorGrid, b: FloorGrid, full: FloorGrid, rng, distance_m: float = PARTNER_DISTANCE_M
) -> tuple | None:
    """A cell in zone ``a`` and one in zone ``b`` ``distance_m`` apart (within 5 cm) with
    free floor between them, or None."""
    ca = (np.argwhere(a.free) + 0.5) * a.cell_m
    cb = (np.argwhere(b.free) + 0.5) * b.cell_m
    if not len(ca) or not len(cb):
        return None
    for _ in range(400):
        pa = ca[int(rng.integers(len(ca)))]
        d = np.linalg.norm(cb - pa, axis=1)
        near = np.nonzero(np.abs(d - distance_m) < 0.05)[0]
        if len(near):
            pb = cb[near[int(rng.integers(len(near)))]]
            if full.segment_free(pa, pb):
                return pa, pb
    return None


def _eroded(grid: FloorGrid, *keep: np.ndarray) -> FloorGrid:
    """``grid`` with every free cell next to a blocked one blocked too (but the cells of ``keep``)."""
    free = grid.free
    inner = free[1:-1, 1:-1] & free[:-2, 1:-1] & free[2:, 1:-1] & free[1:-1, :-2] & free[1:-1, 2:]
    out = np.zeros_like(free)
    out[1:-1, 1:-1] = inner
    for xy in keep:
        out[grid.cell(xy)] = free[grid.cell(xy)]
    return dataclasses.replace(grid, free=out)


PENETRATION_LIMIT_M = 0.02
"""Deepest body-furniture penetration [m] a timeline step may cause (MuJoCo contacts)."""

FLOOR_TOLERANCE_M = 0.01
"""How far [m] below the floor a step may put any point of the body."""


class _Guard:
    """Checks a person's new frames for penetration of the furniture and of the people simulated
    before them (whose frames at the same times are known)."""

    def __init__(self, p: Performer, room: Room, others: list[Performer]):
        self.p, self.others = p, others
        self.furniture = FurnitureContacts(p.body, room)
        self.bodies = BodyContacts([p.body] + [o.body for o in others]) if others else None

    def violated(self, start: int) -> bool:
        """True if a frame from ``start`` on sinks deeper than ``PENETRATION_LIMIT_M`` into the
        furniture or another person, or ``FLOOR_TOLERANCE_M`` into the floor."""
        for t in range(start, self.p.num_frames):
            if self.furniture.depth_m(self.p.qpos[t]) > PENETRATION_LIMIT_M:
                return True
            if self.p.vertices[t][:, 2].min() < -FLOOR_TOLERANCE_M:
                return True
            if self.bodies is not None:
                q = [self.p.qpos[t]] + [o.qpos[min(t, o.num_frames - 1)] for o in self.others]
                if self.bodies.depth_m(q, person=0) > PENETRATION_LIMIT_M:
                    return True
        return False


def _attempt(p: Performer, guard: _Guard | None, step, *args) -> bool:
    """Runs ``step(*args)``; undoes it and returns False when :meth:`_Guard.violated` finds one of
    its frames too deep in furniture, another person or the floor."""
    mark = p.mark()
    step(*args)
    if guard is not None and guard.violated(mark[0]):
        p.rollback(mark)
        return False
    return True


class _Deck:
    """A person's activities in a seeded shuffled order, each once a round: :meth:`draw` takes
    the next, shuffling a new round when one ends."""

    def __init__(self, rng: np.random.Generator, activities: tuple[str, ...]):
        self.rng, self.activities, self.left = rng, activities, []

    def draw(self) -> str:
        if not self.left:
            self.left = [str(a) for a in self.rng.permutation(self.activities)]
        return self.left.pop()


def _timeline(
    p: Performer,
    room: Room,
    grid: FloorGrid,
    seats: list[Furniture],
    beds: list[Furniture],
    pool,
    rng: np.random.Generator,
    total: int,
    fall_at: int,
    meeting=None,
    guard: _Guard | None = None,
) -> None:
    """Fills ``p`` up to ``total`` frames; ``meeting`` = (frame, where, partner xy, action).

    With ``guard``, a step (walk, seat, bed, in-place action) that would sink the body deeper than
    ``PENETRATION_LIMIT_M`` into furniture or a person simulated before, or ``FLOOR_TOLERANCE_M``
    into the floor, is undone and replaced by a second of standing.
    """
    reach = {"seat": bool(seats), "bed": bool(beds), "jog": True}
    deck = _Deck(rng, (*pool, *(v for v in VISITS if reach[v] for _ in range(VISITS[v]))))
    while p.num_frames < total:
        if p.num_frames >= fall_at:
            # Pushed forward, back or sideways (MuJoCo physics, furniture colliding); a fall that
            # sinks deeper than the limits into furniture, someone else or the floor (soft
            # contacts let a hard landing in) is tried the other ways, and without a clear way
            # the person stays standing.
            speed = float(rng.uniform(0.8, 1.5))
            for turn in rng.permutation([0.0, np.pi, np.pi / 2, -np.pi / 2]):
                angle = p.heading + float(turn)
                push = np.array([np.cos(angle) * speed, np.sin(angle) * speed, 0.0])
                frames = total - p.num_frames
                if _attempt(p, guard, p.fall, push, frames, room):
                    return
            p.act("stand", ActionParams(), total - p.num_frames, duration_s=total / p.fps)
            return
        stop = fall_at
        if meeting is not None:
            frame, where, partner, action = meeting
            # Leave early: straight-line distance at a slow pace plus slack for detours and the shuffle.
            travel = (np.linalg.norm(where - p.root) / 0.5 + 3.0) * p.fps
            if p.num_frames >= frame - travel:
                # The way to a meeting cannot be skipped: a walk that brushes furniture is retried
                # keeping one, then two cells farther from it (the last try stands, whatever it
                # touches).
                way = grid
                for _ in range(3):
                    if _attempt(p, guard, _walk_to, p, way, where, frame):
                        break
                    way = _eroded(way, p.root, where)
                else:
                    _walk_to(p, way, where, frame)
                facing = float(np.arctan2(*(partner - where)[::-1]))
                _step_to(p, where, facing, "stand", frame)
                while p.num_frames < frame:
                    p.frame("stand", {})
                p.act(action, ActionParams(), total - p.num_frames)
                meeting = None
                continue
            stop = min(stop, int(frame - travel))
        activity = "walk" if rng.random() < WALK_PROBABILITY else deck.draw()
        if activity == "walk":
            ii, jj = np.nonzero(grid.free)
            k = int(rng.integers(len(ii)))
            done = _attempt(p, guard, _walk_to, p, grid, grid.center(ii[k], jj[k]), stop)
        elif activity == "bed":
            bed = beds[int(rng.integers(len(beds)))]
            done = _attempt(p, guard, _lie_on, p, grid, room, bed, rng, stop, stop >= total)
        elif activity == "seat":
            seat = seats[int(rng.integers(len(seats)))]
            done = _attempt(p, guard, _sit_on, p, grid, seat, rng, stop, stop >= total)
        elif activity == "jog":
            done = _attempt(p, guard, _jog, p, grid, room, rng, stop)
        else:
            params = ActionParams.draw(rng)
            done = _attempt(p, guard, p.act, activity, params, max(1, stop - p.num_frames))
        if not done:
            p.act("stand", ActionParams(), max(1, stop - p.num_frames), duration_s=1.0)


def simulate_episode(
    room: Room,
    identity: Identity | list[Identity],
    duration_s: float,
    fps: float,
    seed: int,
    actions: tuple[str, ...] | None = None,
    allow_fall: bool = True,
    interaction: bool = True,
) -> Episode:
    """The :class:`Episode` of :func:`simulate_performers` (same arguments)."""
    performers = simulate_performers(
        room, identity, duration_s, fps, seed, actions, allow_fall, interaction
    )
    return episode_of(room, performers, seed)


def simulate_performers(
    room: Room,
    identity: Identity | list[Identity],
    duration_s: float,
    fps: float,
    seed: int,
    actions: tuple[str, ...] | None = None,
    allow_fall: bool = True,
    interaction: bool = True,
) -> list[Performer]:
    """One to three people go about the room for ``duration_s``: walks between the in-place
    actions, jogs, sitting on the room's seats and lying on its beds (drawn from a deck, each
    as often as the others: ``WALK_PROBABILITY``), a fall, and for two or more people an
    interaction (shake hands or hand over) between the first two.

    Each timeline begins up to ``LEAD_IN_S`` before the episode (that part is cut off). Each person
    keeps to a zone of the floor ``ZONE_BUFFER_M`` from the others' zones, so walks
    never collide; the interaction happens across the gap, the two facing each other
    ``PARTNER_DISTANCE_M`` apart.

    Args:
      room: where.
      identity: who (one identity or a list of up to ``MAX_PEOPLE``).
      duration_s: length [s].
      fps: frame rate [1/s].
      seed: seed of the timelines (order, durations, sides, amplitudes, goals).
      actions: in-place actions to draw from (default: all of ``IN_PLACE``).
      allow_fall: let a timeline end with a fall (physics), with ``FALLS_PER_MINUTE`` a minute
        up to ``FALL_PROBABILITY``, in episodes of at least twice the longest fall window.
      interaction: schedule an interaction when there are two or more people.

    Raises:
      InputError: bad duration, frame rate or number of people, or an unknown action.
    """
    people = [identity] if isinstance(identity, Identity) else list(identity)
    if not 1 <= len(people) <= MAX_PEOPLE:
        raise InputError(f"an episode holds 1 to {MAX_PEOPLE} people (got {len(people)})")
    if duration_s <= 0 or fps <= 0:
        raise InputError(f"duration ({duration_s} s) and fps ({fps} 1/s) must be positive")
    pool = tuple(actions) if actions is not None else IN_PLACE
    unknown = [a for a in pool if a not in ACTIONS]
    if unknown:
        raise InputError(f"unknown actions {unknown}; known: {', '.join(ACTIONS)}")
    shown = int(round(duration_s * fps))
    lead = int(round(min(LEAD_IN_S, LEAD_IN_SHARE * duration_s) * fps))
    total = lead + shown
    rng = np.random.default_rng([int(seed), 2718])
    full = walkable_grid(room)
    zones = _zones(full, len(people), rng)
    meetings: list = [None] * len(people)
    if interaction and len(people) >= 2 and shown >= 10 * fps:
        distance = _partner_distance_m(people[0], people[1], fps)
        pair = _meeting_points(zones[0], zones[1], full, rng, distance)
        if pair is not None:
            frame = lead + int(rng.uniform(0.3, 0.6) * shown)
            action = str(rng.choice(["shake_hands", "hand_over"]))
            meetings[0] = (frame, pair[0], pair[1], action)
            meetings[1] = (frame, pair[1], pair[0], action)
    starts = []
    for k, (who, zone) in enumerate(zip(people, zones, strict=True)):
        sub = np.random.default_rng([int(seed), 2718, k])
        cells = np.argwhere(zone.free)
        start = (cells[int(sub.integers(len(cells)))] + 0.5) * zone.cell_m
        p = Performer(who, fps, start, float(sub.uniform(-np.pi, np.pi)), seed=hash_seed(seed, k))
        p.act("stand", ActionParams(), total, duration_s=float(sub.uniform(0.5, 1.0)))
        fall_at = total
        long_enough = shown >= 2 * FALL_WINDOW_S[1] * fps
        chance = min(FALL_PROBABILITY, FALLS_PER_MINUTE * duration_s / 60.0)
        if allow_fall and long_enough and sub.random() < chance:
            fall_at = total - int(round(sub.uniform(*FALL_WINDOW_S) * fps))
        starts.append((p, zone, sub, fall_at))
    # Those who fall are simulated after the others: a fall can leave its zone, and only then
    # does its guard know where everyone else is (a fall into someone is tried the other ways).
    done: list[Performer] = []
    for k in sorted(range(len(people)), key=lambda k: (starts[k][3] < total, k)):
        p, zone, sub, fall_at = starts[k]
        seats = [f for f in room.furniture if _usable_seat(p, room, zone, f)]
        beds = [f for f in room.furniture if f.kind == "bed" and _bed_side(p, room, zone, f)]
        guard = _Guard(p, room, list(done))
        _timeline(p, room, zone, seats, beds, pool, sub, total, fall_at, meetings[k], guard)
        done.append(p)
    for p, *_ in starts:
        p.drop_lead_in(lead)
    return [s[0] for s in starts]
