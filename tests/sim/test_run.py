"""The running gait: flights with both feet off the floor, the planted foot held through each
stance, the pelvis at a nearly steady speed, and no keypoint over the 10 m/s bar."""

import numpy as np
import pytest

from rfworld.sim import draw_identity
from rfworld.sim.performer import Performer
from rfworld.sim.plausibility import contact_foot_skate_mps
from rfworld.sim.run import run_frame
from rfworld.sim.walk import JOG, WALK

R_HIP, L_HIP = 8, 11


def _jog(seed: int):
    p = Performer(draw_identity(seed, 0), 30, np.zeros(2), 0.0)
    hip, speed = p.gait_calibration(JOG)
    p.walk(np.array([[0.0, 0.0], [8.0, 0.0]]), 1000, JOG)
    verts = np.stack(p.vertices)
    low = np.stack([[v[m, 2].min() for m in p.body._foot_sides] for v in verts])  # [T, 2] [m]
    feet = np.stack([p.body.foot_centers_xy(v) for v in verts])  # [T, 2, 2] [m]
    return p, hip, speed, np.stack(p.keypoints), low, feet


def test_the_gait_alternates_stances_with_flights():
    """Over a stride each leg stands for its stance fraction, half a stride apart, and the body
    flies in between."""
    identity = draw_identity(0, 0)
    phases = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    stance = [run_frame(ph, 1.0, identity, 0.5, JOG).stance for ph in phases]
    for foot in (0, 1):
        assert np.mean([s == foot for s in stance]) == pytest.approx(JOG.stance_fraction, abs=3e-3)
    flying = np.mean([s is None for s in stance])
    assert flying == pytest.approx(1 - 2 * JOG.stance_fraction, abs=3e-3)
    assert not WALK.runs and JOG.runs


def test_a_jog_flies_holds_its_planted_foot_and_stays_under_the_speed_bar():
    for seed in range(3):
        p, hip, speed, kp, low, feet = _jog(seed)
        steady = slice(30, len(kp) - 30)  # after the start's ramp, before the stop's
        flying = (low[steady] > 0.002).all(1)
        assert 0.1 < flying.mean() < 0.5  # flights between the steps
        # The foot on the floor does not slide while the body stands on it.
        on_floor = np.zeros(len(kp), bool)
        on_floor[steady] = low[steady].min(1) < 1e-6
        slide = contact_foot_skate_mps(feet, low, 30, on_floor & np.roll(on_floor, -1))
        assert np.median(slide) < 0.01 and slide.max() < 0.05
        # The pelvis passes over the planted foot at about the gait's speed, as it flies.
        root = kp[:, [R_HIP, L_HIP]].mean(1)[:, :2]
        v = np.linalg.norm(np.diff(root, axis=0), axis=1)[steady] * 30
        assert np.abs(v / speed - 1).max() < 0.1
        assert abs(speed - p.identity.walk_speed_mps * JOG.speed_factor) < 0.02
        # No keypoint anywhere in the jog is over 10 m/s (a real jog's swing foot: 6-8 m/s).
        assert np.linalg.norm(np.diff(kp, axis=0), axis=-1).max() * 30 < 10.0
