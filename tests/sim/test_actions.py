"""Each action's keypoints do what the action says (independent geometric checks on keypoints)."""

import numpy as np
import pytest

from rfworld.sim import draw_identity
from rfworld.sim.actions import ACTION_CLASSES
from rfworld.sim.furniture import SEAT_HEIGHT_M
from rfworld.sim.motions import ACTIONS, ActionParams
from rfworld.sim.performer import Performer
from rfworld.sim.room_generator import generate_room
from rfworld.sim.timeline import IN_PLACE, simulate_episode

HEAD, R_WRIST, L_WRIST, R_HIP, L_HIP, R_ANKLE, L_ANKLE = 0, 4, 7, 8, 11, 10, 13
NEAR_HEAD_M = 0.2
SEAT_TOLERANCE_M = 0.10


def perform(name, side=1, identity=3):
    p = Performer(draw_identity(identity, 0), 30, np.zeros(2), 0.0)
    p.act("stand", ActionParams(), 10)
    p.act(name, ActionParams(side=side), 10_000)
    kp = np.stack(p.keypoints)
    assert p.labels[10:] == [name] * (len(p.labels) - 10)
    return kp, kp[0]


def wrist(side):
    return R_WRIST if side > 0 else L_WRIST


@pytest.mark.parametrize("side", [1, -1])
def test_arm_actions(side):
    w = wrist(side)
    kp, rest = perform("wave", side)
    assert (kp[:, w, 2] > kp[:, HEAD, 2] + 0.1).any()  # the hand goes above the head
    kp, _ = perform("drink", side)
    assert np.linalg.norm(kp[:, w] - kp[:, HEAD], axis=1).min() < NEAR_HEAD_M
    kp, _ = perform("phone_call", side)
    assert np.linalg.norm(kp[:, w] - kp[:, HEAD], axis=1).min() < NEAR_HEAD_M
    for name in ("point", "punch"):
        kp, _ = perform(name, side)
        shoulder = kp[:, [2, 5]].mean(1)
        reach = kp[:, w, 0] - shoulder[:, 0]  # the person faces +x
        k = int(np.argmax(reach))
        assert reach[k] > 0.45 and abs(kp[k, w, 2] - shoulder[k, 2]) < 0.25, name
    kp, _ = perform("pick_up", side)
    assert kp[:, w, 2].min() < 0.25  # the hand reaches near the floor


def test_both_arm_actions():
    kp, _ = perform("clap")
    gap = np.linalg.norm(kp[:, R_WRIST] - kp[:, L_WRIST], axis=1)
    assert gap.min() < 0.05 and gap.max() > 0.3  # hands meet and part
    kp, _ = perform("stretch")
    assert ((kp[:, R_WRIST, 2] > kp[:, HEAD, 2]) & (kp[:, L_WRIST, 2] > kp[:, HEAD, 2])).any()


def test_leg_and_body_actions():
    kp, rest = perform("kick")
    hips = kp[:, [R_HIP, L_HIP]].mean(1)
    assert (kp[:, R_ANKLE, 0] - hips[:, 0]).max() > 0.5 and kp[:, R_ANKLE, 2].max() > 0.3
    kp, rest = perform("squat")
    assert rest[[R_HIP, L_HIP], 2].mean() - kp[:, [R_HIP, L_HIP], 2].mean(1).min() > 0.35
    kp, rest = perform("bend")
    drop = rest[HEAD, 2] - kp[:, HEAD, 2].min()
    assert (
        drop > 0.3
        and np.abs(kp[:, [R_HIP, L_HIP], 2].mean(1) - rest[[R_HIP, L_HIP], 2].mean()).max() < 0.02
    )
    kp, rest = perform("jump")
    feet = kp[:, [R_ANKLE, L_ANKLE], 2].min(1)
    assert feet.max() > rest[[R_ANKLE, L_ANKLE], 2].min() + 0.15  # both feet leave the floor
    assert abs(feet[-1] - rest[[R_ANKLE, L_ANKLE], 2].min()) < 0.02  # and land again


def test_turn_around_faces_the_other_way():
    kp, rest = perform("turn_around", side=1)
    left0 = rest[L_HIP, :2] - rest[R_HIP, :2]
    left1 = kp[-1, L_HIP, :2] - kp[-1, R_HIP, :2]
    cos = left0 @ left1 / np.linalg.norm(left0) / np.linalg.norm(left1)
    assert cos < -0.9


def test_sitting_puts_the_hips_at_seat_height_over_the_seat():
    seen = 0
    for seed in range(12):
        room = generate_room("r", "living_room", seed)
        ep = simulate_episode(room, draw_identity(seed, 0), 40.0, 15, seed=seed)
        kp = ep.people[0].keypoints
        for a in ep.actions:
            if a.action != "sit" or a.end_frame - a.start_frame < 5:
                continue
            hips = kp[a.start_frame : a.end_frame, [R_HIP, L_HIP]].mean(1)
            seat = min(
                (f for f in room.furniture if f.kind in SEAT_HEIGHT_M),
                key=lambda f: np.linalg.norm(hips[:, :2].mean(0) - np.asarray(f.center_xy)),
            )
            assert np.abs(hips[:, 2] - SEAT_HEIGHT_M[seat.kind]).max() <= SEAT_TOLERANCE_M
            q = seat.footprint_corners()
            lo, hi = q.min(0), q.max(0)
            assert ((hips[:, :2] >= lo - 0.05) & (hips[:, :2] <= hi + 0.05)).all()
            seen += 1
        if seen >= 3:
            break
    assert seen >= 3


def test_timelines_use_every_class_and_label_every_frame():
    assert set(ACTIONS) <= set(ACTION_CLASSES) and "walk" in ACTION_CLASSES
    used = set()
    wanted = set(IN_PLACE) | {"walk", "sit_down", "sit", "stand_up"}
    for seed in range(30):
        room = generate_room("r", ["living_room", "kitchen"][seed % 2], seed)
        ep = simulate_episode(room, draw_identity(seed, 0), 20.0, 10, seed=seed)
        acts = ep.actions
        assert acts[0].start_frame == 0 and acts[-1].end_frame == ep.num_frames
        assert all(a.end_frame == b.start_frame for a, b in zip(acts, acts[1:], strict=False))
        # A visit is never cut off: the person stands up again unless the episode ends seated.
        for a, b in zip(acts, acts[1:], strict=False):
            after = {"sit_down": "sit", "sit": "stand_up", "lie": "get_up"}.get(a.action)
            assert after in (None, b.action), (seed, a.action, b.action)
        used |= {a.action for a in acts}
        if wanted <= used | {"stand"}:
            break
    assert wanted <= used | {"stand"}


def test_a_timelines_deck_deals_every_activity_once_a_round():
    from rfworld.sim.timeline import _Deck

    deck = _Deck(np.random.default_rng(0), ("a", "b", "b", "c"))
    rounds = [[deck.draw() for _ in range(4)] for _ in range(6)]
    assert all(sorted(r) == ["a", "b", "b", "c"] for r in rounds)
    assert len({tuple(r) for r in rounds}) > 1  # shuffled anew each round


def test_fall_is_simulated_and_ends_on_the_floor():
    from rfworld.sim.fall import simulate_fall
    from rfworld.sim.humanoid import Humanoid

    body = Humanoid(1.8)
    body.pose(np.array([1.0, 1.0]), 0.0, {})
    result = simulate_fall(body, body.data.qpos.copy(), np.array([1.2, 0.0, 0.0]), 3.0, 30)
    head = result.keypoints[:, HEAD, 2]
    assert head[0] > 1.5 and head[-1] < 0.5
    assert result.vertices[..., 2].min() > -0.03  # contacts hold the body at the floor
    # Free fall at first: the head's vertical speed grows, it is not a keyframed blend.
    v = np.diff(head[:8]) * 30
    assert v[-1] < v[0] - 0.5
    # The pushed body ends up displaced along the push.
    assert result.keypoints[-1, [R_HIP, L_HIP], 0].mean() > 1.2


def test_episodes_open_on_people_already_at_what_they_do():
    from rfworld.sim.timeline import LEAD_IN_S, simulate_performers

    room = generate_room("r", "living_room", 3)
    first = set()
    for seed in range(6):
        (p,) = simulate_performers(room, draw_identity(seed, 0), 3.0, 10, seed=seed)
        assert p.num_frames == 30 and len(p.qpos) == len(p.keypoints) == len(p.vertices) == 30
        first.add(p.labels[0])
    # Every timeline starts standing for 0.5-1 s, which the LEAD_IN_S cut off takes away.
    assert LEAD_IN_S >= 1.0 and first != {"stand"}


def test_dropping_a_lead_in_keeps_the_later_frames_of_every_record():
    p = Performer(draw_identity(1, 0), 10, np.zeros(2), 0.0)
    p.act("wave", ActionParams(), 12)
    p.act("clap", ActionParams(), 8)
    kept = (p.qpos[5].copy(), p.keypoints[5].copy(), p.vertices[5].copy(), p.labels[5])
    p.drop_lead_in(5)
    assert p.num_frames == 15 and len(p.qpos) == len(p.keypoints) == len(p.vertices) == 15
    assert p.labels[0] == kept[3] == "wave" and p.labels[-1] == "clap"
    for got, want in zip((p.qpos[0], p.keypoints[0], p.vertices[0]), kept[:3], strict=False):
        np.testing.assert_array_equal(got, want)


def test_timelines_can_end_with_a_fall():
    room = generate_room("r", "corridor", 4)
    falls = 0
    for seed in range(6):
        ep = simulate_episode(room, draw_identity(seed, 0), 12.0, 30, seed=seed)
        if ep.actions[-1].action == "fall":
            falls += 1
            assert ep.people[0].keypoints[-1, HEAD, 2] < 0.5
    assert falls >= 1


def test_jog_is_faster_with_more_knee_flexion_than_walk():
    from rfworld.sim.walk import JOG, WALK

    out = {}
    for gait in (WALK, JOG):
        p = Performer(draw_identity(2, 0), 30, np.zeros(2), 0.0)
        p.walk(np.array([[0.0, 0.0], [8.0, 0.0]]), 1000, gait)
        kp = np.stack(p.keypoints)
        root = kp[:, [R_HIP, L_HIP]].mean(1)[:, :2]
        knee = np.linalg.norm(kp[:, R_HIP] - kp[:, R_ANKLE], axis=1)  # short = flexed
        out[gait.name] = (np.median(np.linalg.norm(np.diff(root, axis=0), axis=1)) * 30, knee.min())
        assert set(p.labels) == {gait.name}
    assert out["jog"][0] > 1.5 * out["walk"][0]
    assert out["jog"][1] < out["walk"][1]


def test_penetration_measure_sees_a_body_inside_furniture_and_none_outside():
    from rfworld.sim.humanoid import Humanoid
    from rfworld.sim.plausibility import furniture_penetration_m
    from rfworld.sim.room import Furniture, Room, shoebox_room

    base = shoebox_room("p", (5.0, 6.0, 2.7))
    cabinet = Furniture("cabinet", (2.0, 3.0), (1.0, 0.5, 1.0), 0.0)
    room = Room(base.name, base.kind, base.size, (cabinet,), base.mesh, base.radar)
    body = Humanoid(1.75)
    body.pose(np.array([2.0, 3.15]), 0.0, {})  # pelvis 15 cm inside the cabinet's back half
    inside = body.data.qpos.copy()
    body.pose(np.array([2.0, 4.2]), 0.0, {})  # a metre clear of it
    outside = body.data.qpos.copy()
    depth = furniture_penetration_m(body, np.stack([inside, outside]), room)
    assert depth[0] > 0.1 and depth[1] == 0.0


def test_two_and_three_people_keep_apart_and_interact():
    interactions = 0
    for seed in range(4):
        n = 2 + seed % 2
        room = generate_room("r", ["living_room", "office"][seed % 2], seed)
        ep = simulate_episode(
            room, [draw_identity(10 + 3 * seed + i, 0) for i in range(n)], 24.0, 15, seed=seed
        )
        assert len(ep.people) == n
        falling = np.zeros((n, ep.num_frames), bool)
        for a in ep.actions:
            falling[a.person, a.start_frame : a.end_frame] |= a.action == "fall"
        pelvis = [p.keypoints[:, [R_HIP, L_HIP]].mean(1)[:, :2] for p in ep.people]
        for i in range(n):
            for j in range(i + 1, n):
                upright = ~(falling[i] | falling[j])
                gap = np.linalg.norm(pelvis[i] - pelvis[j], axis=1)[upright]
                assert gap.min() > 0.45, (seed, i, j)
        meet = [a for a in ep.actions if a.action in ("shake_hands", "hand_over")]
        if meet:
            a, b = sorted(meet, key=lambda m: m.person)
            assert (a.person, b.person) == (0, 1)
            assert (a.start_frame, a.end_frame, a.action) == (b.start_frame, b.end_frame, b.action)
            wrists = np.linalg.norm(
                ep.people[0].keypoints[a.start_frame : a.end_frame, R_WRIST]
                - ep.people[1].keypoints[a.start_frame : a.end_frame, R_WRIST],
                axis=1,
            )
            assert wrists.min() < 0.26  # the hands meet (wrists a hand-breadth or two apart)
            interactions += 1
    assert interactions >= 3


def test_lying_on_the_bed():
    lies = 0
    for seed in range(12):
        room = generate_room("b", "bedroom", seed)
        bed = next(f for f in room.furniture if f.kind == "bed")
        ep = simulate_episode(room, draw_identity(seed, 0), 40.0, 15, seed=seed)
        kp = ep.people[0].keypoints
        labels = [a.action for a in ep.actions]
        for a in ep.actions:
            if a.action != "lie":
                continue
            k = labels.index("lie", 0)
            assert labels[k - 1] == "lie_down"
            s = slice(a.start_frame, a.end_frame)
            pelvis = kp[s, [R_HIP, L_HIP]].mean(1)
            h = bed.size[2]
            assert (pelvis[:, 2] > h).all() and (pelvis[:, 2] < h + 0.25).all()
            assert np.abs(kp[s, HEAD, 2] - kp[s, L_ANKLE, 2]).max() < 0.15  # lying flat
            q = bed.footprint_corners()
            assert ((pelvis[:, :2] >= q.min(0)) & (pelvis[:, :2] <= q.max(0))).all()
            headboard = np.asarray(bed.center_xy) - bed.front * bed.size[1] / 2
            feet_end = np.asarray(bed.center_xy) + bed.front * bed.size[1] / 2
            head = kp[a.start_frame, HEAD, :2]
            assert np.linalg.norm(head - headboard) < np.linalg.norm(head - feet_end)
            lies += 1
        if lies >= 4:
            break
    assert lies >= 4


def test_timelines_keep_out_of_furniture_other_people_and_the_floor():
    from rfworld.sim.plausibility import body_body_penetration_m, furniture_penetration_m
    from rfworld.sim.timeline import simulate_performers

    for seed, kind in enumerate(["living_room", "bedroom", "office"]):
        room = generate_room("c", kind, seed)
        people = [draw_identity(40 + 3 * seed + i, 0) for i in range(seed + 1)]
        performers = simulate_performers(room, people, 20.0, 30, seed=seed)
        for p in performers:
            upright = np.array([label != "fall" for label in p.labels])
            depth = furniture_penetration_m(p.body, np.stack(p.qpos)[upright], room)
            assert depth.max(initial=0.0) <= 0.02
            assert (
                min(v[:, 2].min() for v, u in zip(p.vertices, upright, strict=True) if u) >= -0.01
            )
        if len(performers) > 1:
            depth = body_body_penetration_m(
                [p.body for p in performers], [np.stack(p.qpos) for p in performers]
            )
            assert depth.max() <= 0.02
