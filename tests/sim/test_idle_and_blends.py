"""Living bodies in motion: blends between motions keep joints under the speed limits and hand over
to the new motion; still bodies sway about planted feet; the breathing surface moves the front of
the trunk along its normals."""

import numpy as np
import pytest

from rfworld.datasets.schema import SKELETON_EDGES
from rfworld.sim import Humanoid, draw_identity, shoebox_room
from rfworld.sim.actions import ACTION_CLASSES
from rfworld.sim.idle import CHANNELS, IdleMotion
from rfworld.sim.motions import ACTIONS, ActionParams
from rfworld.sim.performer import BLEND_S, Performer
from rfworld.sim.plausibility import contact_foot_skate_mps
from rfworld.sim.timeline import simulate_performers

FAST = ("jump", "punch", "kick", "fall")
"""Actions allowed joints over 10 m/s."""


def _speeds(keypoints: list, fps: float) -> tuple[np.ndarray, np.ndarray]:
    kp = np.stack(keypoints)
    joint = np.linalg.norm(np.diff(kp, axis=0), axis=-1).max(-1) * fps
    root = np.linalg.norm(np.diff(kp[:, [8, 11], :2].mean(1), axis=0), axis=-1) * fps
    return joint, root


def test_idle_channels_have_their_rms():
    m = IdleMotion.draw(np.random.default_rng(0))
    t = np.arange(0, 3000, 0.25)
    angles = np.array([list(m.angles(s).values()) for s in t])
    rms = np.sqrt((angles**2).mean(0))
    assert rms == pytest.approx([r for _, r in CHANNELS.values()], rel=0.2)
    assert all(v == 0 for v in m.joints(12.3, 0.0, 0.0).values())


def test_blend_hands_over_to_the_new_motion_without_a_jump():
    fps = 30.0
    p = Performer(draw_identity(2, 0), fps, np.zeros(2), 0.0)
    p.act("wave", ActionParams(), 10_000)
    start = p.num_frames
    p.act("clap", ActionParams(), 10_000)
    joint, _ = _speeds(p.keypoints, fps)
    assert joint.max() < 10.0
    # Past the blend the pose is the clap's own.
    spec = ACTIONS["clap"]
    n = int(round(spec.duration_s * fps))
    i = int(np.ceil(2 * BLEND_S * fps)) + 2
    want = {**p.body.neutral, "lowerbackrx": p.identity.posture_lean_rad}
    want |= spec.motion(i / (n - 1), ActionParams(), n / fps).joints
    got = p.qpos[start + i]
    for name, adr in p.body.joint_addresses.items():
        assert got[adr] == pytest.approx(want.get(name, 0.0), abs=1e-9)


def test_timelines_keep_joint_and_root_speed_limits():
    room = shoebox_room("r", (5.0, 6.0, 2.7))
    people = [draw_identity(i, 0) for i in (3, 4)]
    fps = 30.0
    for p in simulate_performers(room, people, 25.0, fps, seed=5):
        joint, root = _speeds(p.keypoints, fps)
        labels = np.array(p.labels)
        pair = [(a, b) for a, b in zip(labels[:-1], labels[1:], strict=True)]
        fast = np.array([a in FAST or b in FAST for a, b in pair])
        loose = np.array([a in ("jog", "fall") or b in ("jog", "fall") for a, b in pair])
        assert joint[~fast].max(initial=0) <= 10.0
        assert root[~loose].max(initial=0) <= 3.0


def test_a_standing_body_sways_over_planted_feet():
    fps = 30.0
    p = Performer(draw_identity(5, 0), fps, np.zeros(2), 0.0, seed=1)
    p.act("stand", ActionParams(), 10_000, duration_s=30.0)
    kp = np.stack(p.keypoints)[int(fps) :]
    pelvis = kp[:, [8, 11]].mean(1)
    sway = np.linalg.norm(pelvis[:, :2] - pelvis[:, :2].mean(0), axis=1)
    assert 0.002 < np.sqrt((sway**2).mean()) < 0.02  # a few mm to 2 cm
    moving = np.linalg.norm(np.diff(kp, axis=0), axis=-1).max(-1) * fps
    assert (moving > 1e-3).mean() > 0.9  # never frozen
    bones = np.stack([np.linalg.norm(kp[:, a] - kp[:, b], axis=-1) for a, b in SKELETON_EDGES], 1)
    assert np.ptp(bones, axis=0).max() < 0.005  # the skeleton stays rigid
    verts = np.stack(p.vertices)
    low = np.stack([[v[m, 2].min() for m in p.body._foot_sides] for v in verts])
    skate = contact_foot_skate_mps(p.body.foot_centers_xy(verts), low, fps)
    assert np.median(skate) < 0.005


def test_breathing_moves_the_sternum_outward_along_the_heading():
    body = Humanoid(1.75)
    for heading in (0.0, 1.1):
        body.pose(np.zeros(2), heading, {})
        d = body.breathing_offsets(body.data.qpos.copy(), 0.01, 0.004)
        size = np.linalg.norm(d, axis=1)
        assert size.max() == pytest.approx(0.01, rel=1e-4)
        facing = np.array([np.cos(heading), np.sin(heading), 0.0])
        moved = size > 0
        assert (d[moved] @ facing > 0).all()  # the front moves, outward
        assert moved.mean() < 0.05  # and nothing else
        assert np.linalg.norm(d[moved].mean(0) / np.linalg.norm(d[moved].mean(0)) - facing) < 0.05


def test_every_action_class_is_known_to_the_idle_or_blend_rules():
    from rfworld.sim.idle import STILLNESS
    from rfworld.sim.vitals import EXERTION, LYING

    assert set(STILLNESS) | set(EXERTION) | set(LYING) <= set(ACTION_CLASSES)
