"""Scripted in-place actions: joint-angle keyframes over normalised time, varied per seed.

An action is a function of progress u in [0, 1], its parameters and its length [s] returning a
:class:`MotionFrame`: joint angles
[rad] over the neutral pose, extra root height [m] and a heading offset [rad]. Root position is not
scripted: the episode keeps the contact foot planted, so squats, sits and jumps move the pelvis the
way the legs dictate. Joint signs (shared/notes/motion.md): hip flexion = -femurrx, knee flexion =
+tibiarx, ankle plantarflexion = +footrx, shoulder flexion = +humerusrx (neutral -0.55), arm
adduction across the chest = -rhumerusry / +lhumerusry, elbow flexion = +radiusrx, trunk flexion =
+lowerbackrx / upperbackrx / thoraxrx.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

NEUTRAL_SHOULDER = -0.55
"""humerusrx of the neutral pose (arms hanging) [rad]."""


@dataclass(frozen=True)
class MotionFrame:
    """One frame of an action: ``joints`` [rad], ``root_dz`` [m] and ``heading_offset`` [rad]."""

    joints: dict[str, float] = field(default_factory=dict)
    root_dz: float = 0.0
    heading_offset: float = 0.0


@dataclass(frozen=True)
class ActionParams:
    """Per-performance variation: ``side`` (+1 right, -1 left), ``amplitude`` and ``speed`` factors,
    and for sitting the hip (= knee) flexion [rad] that puts the pelvis at the seat's height."""

    side: int = 1
    amplitude: float = 1.0
    speed: float = 1.0
    sit_flexion: float = 1.5

    @classmethod
    def draw(cls, rng: np.random.Generator) -> ActionParams:
        return cls(
            side=int(rng.choice([-1, 1])),
            amplitude=float(rng.uniform(0.85, 1.15)),
            speed=float(rng.uniform(0.85, 1.2)),
        )


def smooth(x: float) -> float:
    """Smoothstep on [0, 1]."""
    x = float(np.clip(x, 0.0, 1.0))
    return x * x * (3 - 2 * x)


def keys(u: float, frames: list[tuple[float, dict[str, float]]]) -> dict[str, float]:
    """Smoothstep interpolation between keyframes (u_k, joints_k); missing joints count as 0."""
    names = {n for _, j in frames for n in j}
    if u <= frames[0][0]:
        return dict(frames[0][1])
    for (u0, a), (u1, b) in zip(frames[:-1], frames[1:], strict=True):
        if u <= u1:
            w = smooth((u - u0) / max(u1 - u0, 1e-9))
            return {n: (1 - w) * a.get(n, 0.0) + w * b.get(n, 0.0) for n in names}
    return dict(frames[-1][1])


NEUTRAL_ARM_RZ = 1.5
"""|humerusrz| of the neutral pose (arms down at the sides) [rad]."""


def _arm(
    side: int, shoulder: float, elbow: float = 0.25, across: float = 0.0, lift: float = 0.0
) -> dict[str, float]:
    """One arm (side +1 right, -1 left): shoulder flexion [rad] from hanging, elbow flexion [rad],
    rotation of the arm toward the midline [rad] and sideways lift of the upper arm [rad]."""
    s = "r" if side > 0 else "l"
    return {
        f"{s}humerusrx": NEUTRAL_SHOULDER + shoulder,
        f"{s}radiusrx": elbow,
        f"{s}humerusry": across if side > 0 else -across,
        f"{s}humerusrz": -(NEUTRAL_ARM_RZ - lift) if side > 0 else NEUTRAL_ARM_RZ - lift,
    }


def _legs(hip: float, knee: float, ankle: float = 0.0, sides: str = "lr") -> dict[str, float]:
    out = {}
    for s in sides:
        out |= {f"{s}femurrx": -hip, f"{s}tibiarx": knee, f"{s}footrx": ankle}
    return out


def _trunk(flex: float) -> dict[str, float]:
    return {"lowerbackrx": flex * 0.4, "upperbackrx": flex * 0.3, "thoraxrx": flex * 0.3}


def stand(u, p, seconds):
    return MotionFrame({"lowerbackrx": 0.02 * np.sin(2 * np.pi * u)})


def wave(u, p, seconds):
    up = smooth(min(u, 1 - u) * 6)
    swing = 0.5 * p.amplitude * np.sin(2 * np.pi * 3 * u) * up
    a = _arm(p.side, 3.05 * up, elbow=0.4 + swing)
    return MotionFrame(a)


def drink(u, p, seconds):
    # Hand (cup) to the mouth: the arm angles came from a search for the wrist 10 cm in front of
    # and below the head centre.
    w = smooth(min(u, 1 - u) * 4)
    return MotionFrame(_arm(p.side, 1.5 * w, elbow=0.25 + 2.15 * w, across=0.6 * w, lift=-0.6 * w))


def phone_call(u, p, seconds):
    # Hand at the ear (wrist about 10 cm beside the head centre).
    w = smooth(min(u, 1 - u) * 6)
    return MotionFrame(_arm(p.side, 1.75 * w, elbow=0.25 + 2.15 * w, across=0.6 * w))


def clap(u, p, seconds):
    # Both hands meet in front of the chest four times.
    up = smooth(min(u, 1 - u) * 5)
    together = 0.5 + 0.5 * np.cos(2 * np.pi * 4 * u)
    joints = {}
    for side in (1, -1):
        joints |= _arm(
            side, 0.5 * up, elbow=1.4 * up, across=(0.3 + 0.3 * together) * up, lift=-0.2 * up
        )
    return MotionFrame(joints)


def punch(u, p, seconds):
    frames = [
        (0.0, _arm(p.side, 0.0)),
        (0.3, _arm(p.side, 1.3, elbow=2.0)),
        (0.45, _arm(p.side, 1.55 * p.amplitude, elbow=0.05)),
        (0.6, _arm(p.side, 1.3, elbow=2.0)),
        (1.0, _arm(p.side, 0.0)),
    ]
    return MotionFrame(keys(u, frames) | {"lowerbackrz": 0.2 * p.side * smooth(min(u, 1 - u) * 4)})


def point(u, p, seconds):
    lift = smooth(min(u, 1 - u) * 5)
    return MotionFrame(_arm(p.side, 1.55 * lift, elbow=0.05 + 0.2 * (1 - lift)))


def stretch(u, p, seconds):
    lift = smooth(min(u, 1 - u) * 3)
    joints = _arm(1, 3.1 * lift, elbow=0.1) | _arm(-1, 3.1 * lift, elbow=0.1)
    return MotionFrame(joints | _trunk(-0.25 * lift * p.amplitude))


def kick(u, p, seconds):
    s = "r" if p.side > 0 else "l"
    frames = [
        (0.0, _legs(0, 0.05, sides=s)),
        (0.35, _legs(0.6, 1.4, sides=s)),
        (0.55, _legs(1.2 * p.amplitude, 0.1, sides=s)),
        (0.75, _legs(0.5, 0.9, sides=s)),
        (1.0, _legs(0, 0.05, sides=s)),
    ]
    return MotionFrame(keys(u, frames))


def bend(u, p, seconds):
    down = smooth(min(u, 1 - u) * 3) * p.amplitude
    # The arms hang straight down as the trunk flexes.
    return MotionFrame(_trunk(1.3 * down) | _arm(1, 1.3 * down) | _arm(-1, 1.3 * down))


def squat(u, p, seconds):
    down = smooth(min(u, 1 - u) * 3) * p.amplitude
    return MotionFrame(
        _legs(1.6 * down, 2.3 * down, -0.45 * down)
        | _trunk(0.5 * down)
        | _arm(1, 1.2 * down)
        | _arm(-1, 1.2 * down)
    )


def pick_up(u, p, seconds):
    # Crouch with the trunk forward and reach to the floor beside the feet.
    down = smooth(min(u, 1 - u) * 3)
    return MotionFrame(
        _legs(1.7 * down, 2.2 * down, -0.45 * down)
        | _trunk(1.3 * down)
        | _arm(p.side, 1.0 * down, elbow=0.1)
    )


FLIGHT_S = 0.45
"""Nominal time in the air of a jump [s] (peak height g T^2 / 8, about 0.25 m)."""


def jump(u, p, seconds):
    # Crouch, push off, fly on a ballistic arc (time in the air FLIGHT_S), land and absorb.
    duration_s = seconds
    t = u * duration_s
    t0 = 0.45 * duration_s
    crouch = keys(
        u,
        [
            (0.0, _legs(0, 0.05)),
            (0.25, _legs(0.7, 1.2, -0.3)),
            (0.3, _legs(0.7, 1.2, -0.3)),
            (t0 / duration_s, _legs(0.05, 0.05, 0.4)),
            ((t0 + FLIGHT_S) / duration_s, _legs(0.1, 0.15, 0.2)),
            (0.8, _legs(0.6, 1.0, -0.3)),
            (1.0, _legs(0, 0.05)),
        ],
    )
    dz = 0.0
    flight = FLIGHT_S * p.amplitude
    if t0 <= t <= t0 + flight:
        tau = t - t0
        dz = 9.81 * tau * (flight - tau) / 2  # ballistic: z = g tau (T - tau) / 2
    arms = _arm(1, 0.8 * smooth(min(u, 1 - u) * 4)) | _arm(-1, 0.8 * smooth(min(u, 1 - u) * 4))
    return MotionFrame(crouch | arms, root_dz=dz)


def turn_around(u, p, seconds):
    # A stepping turn: small alternating steps while the heading sweeps half a turn.
    step = np.sin(2 * np.pi * 2 * u)
    legs = _legs(0.0, 0.05) | {
        "lfemurrx": -0.25 * max(step, 0),
        "ltibiarx": 0.6 * max(step, 0),
        "rfemurrx": -0.25 * max(-step, 0),
        "rtibiarx": 0.6 * max(-step, 0),
    }
    return MotionFrame(legs, heading_offset=p.side * np.pi * smooth(u))


HIP_ABOVE_SEAT_M = 0.09
"""Default height [m] of the hip joints above the seat surface when sitting (a thigh's radius)."""


def sit_flexion_for(
    seat_height_m: float,
    thigh_m: float,
    shank_m: float,
    ankle_m: float,
    hip_above_seat_m: float = HIP_ABOVE_SEAT_M,
) -> float:
    """Hip flexion [rad] (knee flexed by the same, shank vertical, foot on the floor) that puts the
    hip joints ``hip_above_seat_m`` over a seat: cos(theta) = (h_hip - h_ankle - shank) / thigh."""
    c = (seat_height_m + hip_above_seat_m - ankle_m - shank_m) / thigh_m
    return float(np.clip(np.arccos(np.clip(c, -1.0, 1.0)), 1.2, 2.0))


def _seated(p: ActionParams) -> dict[str, float]:
    return _legs(p.sit_flexion, p.sit_flexion) | _trunk(0.05)


def lap_hands(w: float) -> dict[str, float]:
    """Both hands moving from hanging (w = 0) to resting on the thighs (w = 1)."""
    return _arm(1, 0.5 * w, elbow=0.6 * w) | _arm(-1, 0.5 * w, elbow=0.6 * w)


def sit_down(u, p, seconds):
    # Lean forward while the knees and hips bend and the hands go to the lap, then sit upright.
    legs = keys(u, [(0.0, _legs(0, 0.05)), (1.0, _legs(p.sit_flexion, p.sit_flexion))])
    lean = 0.6 * np.sin(np.pi * u)
    return MotionFrame(legs | _trunk(0.05 + lean) | lap_hands(smooth(min(1.0, 2 * u))))


def stand_up(u, p, seconds):
    legs = keys(u, [(0.0, _legs(p.sit_flexion, p.sit_flexion)), (1.0, _legs(0, 0.05))])
    lean = 0.7 * np.sin(np.pi * min(1.0, u * 1.2))
    hands = lap_hands(1.0 - smooth(max(0.0, 2 * u - 1.0)))
    return MotionFrame(legs | _trunk(0.05 + lean) | hands)


def sit(u, p, seconds):
    return MotionFrame(_seated(p) | lap_hands(1.0))


PARTNER_DISTANCE_M = 0.95
"""Pelvis-to-pelvis distance [m] of two people facing each other for an interaction."""


def shake_hands(u, p, seconds):
    # Right hands reach forward and in to meet a partner PARTNER_DISTANCE_M away, and shake.
    reach = smooth(min(u, 1 - u) * 4)
    shake = 0.1 * np.sin(2 * np.pi * 3 * u) * smooth(min(u, 1 - u) * 3)
    return MotionFrame(_arm(1, (1.2 + shake) * reach, elbow=0.25 * (1 - reach), across=0.4 * reach))


def hand_over(u, p, seconds):
    # Both reach out with the right hand to the midpoint (the object passes) and take it back.
    reach = smooth(min(u, 1 - u) * 3.5)
    return MotionFrame(
        _arm(1, 1.2 * reach, elbow=0.25 * (1 - reach) + 0.2 * reach, across=0.4 * reach)
        | _trunk(0.1 * reach)
    )


@dataclass(frozen=True)
class ActionSpec:
    """An action: its motion, base duration [s], and what it needs ("seat" or None)."""

    motion: Callable[[float, ActionParams, float], MotionFrame]
    duration_s: float
    needs: str | None = None


ACTIONS: dict[str, ActionSpec] = {
    "stand": ActionSpec(stand, 2.0),
    "wave": ActionSpec(wave, 2.5),
    "drink": ActionSpec(drink, 3.0),
    "phone_call": ActionSpec(phone_call, 4.0),
    "clap": ActionSpec(clap, 2.0),
    "punch": ActionSpec(punch, 1.2),
    "point": ActionSpec(point, 2.0),
    "stretch": ActionSpec(stretch, 3.0),
    "kick": ActionSpec(kick, 1.4),
    "bend": ActionSpec(bend, 2.5),
    "squat": ActionSpec(squat, 2.5),
    "pick_up": ActionSpec(pick_up, 2.5),
    "jump": ActionSpec(jump, 1.5),
    "turn_around": ActionSpec(turn_around, 1.6),
    "sit_down": ActionSpec(sit_down, 1.8, needs="seat"),
    "sit": ActionSpec(sit, 3.0, needs="seated"),
    "stand_up": ActionSpec(stand_up, 1.6, needs="seated"),
    "shake_hands": ActionSpec(shake_hands, 2.5, needs="partner"),
    "hand_over": ActionSpec(hand_over, 2.5, needs="partner"),
}
"""In-place actions by name (walking is the gait in ``rfworld.sim.walk``)."""
