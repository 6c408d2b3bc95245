"""Running: a gait with flight phases (both feet off the floor), for gaits whose stance is
shorter than half a stride (``Gait.stance_fraction`` < 0.5; ``walk.JOG``).

A walking body always has a foot on the floor, and locking that foot makes the pelvis go as the
leg's kinematics push it: with a sinusoidal hip the pelvis surges from about 0.7 to 4.9 m/s within
a jogging stride, and the swing ankle, riding on the surge, reaches 12 m/s. A runner instead
touches down for less than half of each leg's cycle (about 39 % in running, 27 % in sprinting:
Novacheck, Gait & Posture 1998; 33 % here, ``walk.JOG``) and flies between steps, the pelvis passing over the
planted foot at a nearly constant speed. Here each leg's cycle is a stance, in which the knee
gives and recovers and the hip angle is the one that moves the planted foot back relative to the
pelvis at a constant rate, the sole kept parallel to the floor until the heel rises into toe-off,
and a swing, in which the hip flexes back smoothly while the knee folds and unfolds. Stances of the two legs are half a stride apart; between them the body flies,
its root rising on a ballistic arc (``flight_rise_m``).

Phase convention (as ``walk.gait_joints``): one stride is 2 pi; the left stance is centred on
phase pi, the right on 0. Signs as ``walk.gait_joints``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rfworld.sim.identity import Identity
from rfworld.sim.walk import left_foot_x_m, secant_amplitude

GRAVITY_MPS2 = 9.81
"""[m/s^2] for the flight arc."""

STANCE_KNEE_RAD = 0.8
"""Peak knee flexion [rad] of the stance leg at mid-stance (about 46 deg, the landing's give;
runners flex about 40-45 deg)."""

KNEE_FLOOR_RAD = 0.3
"""Knee flexion [rad] at touchdown and toe-off (about 17 deg)."""

STANCE_TOE_OFF_RAD = 0.35
"""Ankle plantarflexion [rad] added over the stance, the heel rising into toe-off (on top of the
angle that keeps the sole parallel to the floor)."""

SWING_ANKLE_RAD = 0.2
"""Extra ankle plantarflexion [rad] at mid-swing."""


@dataclass(frozen=True)
class RunFrame:
    """One frame of the running gait.

    Attributes:
      joints: joint angles [rad] by name.
      stance: 0 (left), 1 (right) or None (flight: both feet off the floor).
      flight: progress through the flight [0, 1] (0 outside flights).
    """

    joints: dict[str, float]
    stance: int | None
    flight: float


def _leg(psi: float, beta: float) -> tuple[bool, float]:
    """(in stance, progress in [0, 1] through the stance or the swing) of a leg at cycle
    position ``psi`` [rad] from its touchdown, with stance fraction ``beta``."""
    psi = psi % (2 * np.pi)
    if psi < 2 * np.pi * beta:
        return True, psi / (2 * np.pi * beta)
    return False, (psi - 2 * np.pi * beta) / (2 * np.pi * (1 - beta))


def _leg_angles(stance: bool, u: float, hip: float, knee: float) -> tuple[float, float, float]:
    """(hip flexion, knee flexion, ankle plantarflexion) [rad] of one leg, ``u`` its progress
    through the stance or the swing, ``hip`` the flexion at touchdown.

    In stance the knee gives and recovers, and the hip angle is the one that moves the ankle
    back relative to the hip at a constant rate (a planar two-segment leg of equal segments:
    ankle offset 2 l sin(theta - k / 2) cos(k / 2), linear in ``u`` from touchdown to toe-off),
    so the pelvis passes over the planted foot at a nearly constant speed. In swing the hip
    flexes back from its toe-off angle as a half cosine while the knee folds and unfolds.
    """
    k0 = KNEE_FLOOR_RAD
    reach = np.sin(hip - k0 / 2) * np.cos(k0 / 2)  # the touchdown offset over 2 l
    if stance:
        k = k0 + (STANCE_KNEE_RAD - k0) * np.sin(np.pi * u)
        theta = k / 2 + np.arcsin(np.clip((1 - 2 * u) * reach / np.cos(k / 2), -1.0, 1.0))
        return float(theta), float(k), float(theta - k) + STANCE_TOE_OFF_RAD * u**2
    return (
        k0 / 2 - (hip - k0 / 2) * np.cos(np.pi * u),
        k0 + (knee - k0) * np.sin(np.pi * u) ** 2,
        (STANCE_TOE_OFF_RAD - hip) * (1 - u) + (hip - k0) * u + SWING_ANKLE_RAD * np.sin(np.pi * u),
    )


def run_frame(
    phase: float, envelope: float, identity: Identity, hip_amplitude_rad: float, gait
) -> RunFrame:
    """The running gait at ``phase`` [rad] with amplitude ``envelope`` [0, 1] for a ``Gait``
    with ``stance_fraction`` < 0.5 and the hip amplitude from ``run_hip_amplitude``."""
    beta = gait.stance_fraction
    start = np.pi * (1 - beta)  # the left touchdown; the right one half a stride later
    legs = [_leg(phase - start, beta), _leg(phase - start - np.pi, beta)]
    hip = envelope * hip_amplitude_rad
    knee = max(KNEE_FLOOR_RAD, envelope * gait.knee_swing_rad)
    (hl, kl, al), (hr, kr, ar) = (_leg_angles(s, u, hip, knee) for s, u in legs)
    arm = envelope * identity.arm_swing_rad
    fl, fr = (h / hip_amplitude_rad if hip_amplitude_rad > 0 else 0.0 for h in (hl, hr))
    elbow = 0.25 + (gait.elbow_rad - 0.25) * envelope
    joints = {
        "lfemurrx": -hl,
        "rfemurrx": -hr,
        "ltibiarx": kl,
        "rtibiarx": kr,
        "lfootrx": al * envelope,
        "rfootrx": ar * envelope,
        # The arms swing against the legs: the left arm back while the left leg is forward.
        "lhumerusrx": -0.55 - arm * fl,
        "rhumerusrx": -0.55 - arm * fr,
        "lradiusrx": elbow + 0.3 * envelope * max(0.0, -fl),
        "rradiusrx": elbow + 0.3 * envelope * max(0.0, -fr),
        "lowerbackrx": identity.posture_lean_rad + gait.lean_rad * envelope,
    }
    stance = 0 if legs[0][0] else 1 if legs[1][0] else None
    flight = 0.0
    if stance is None:  # from a toe-off to the other leg's touchdown, half a stride after its own
        since = (phase - start) % np.pi - 2 * np.pi * beta
        flight = float(np.clip(since / (np.pi * (1 - 2 * beta)), 0.0, 1.0))
    return RunFrame(joints, stance, flight)


def flight_rise_m(gait, cadence_steps_per_s: float) -> float:
    """[m] peak rise of the root in a flight: a ballistic arc over the flight's duration t,
    g t^2 / 8."""
    t = (1 - 2 * gait.stance_fraction) / cadence_steps_per_s
    return GRAVITY_MPS2 * t * t / 8


def stance_travel_m(body, identity: Identity, hip_amplitude_rad: float, gait) -> float:
    """[m] how far the left foot moves back relative to the pelvis over its stance (touchdown to
    toe-off), posed on ``body`` (``sim.humanoid.Humanoid``)."""
    beta = gait.stance_fraction
    start = np.pi * (1 - beta)

    def foot_x(phase: float) -> float:
        return left_foot_x_m(body, run_frame(phase, 1.0, identity, hip_amplitude_rad, gait).joints)

    return abs(foot_x(start) - foot_x(start + 2 * np.pi * beta - 1e-6))


def run_hip_amplitude(body, identity: Identity, gait) -> tuple[float, float]:
    """(hip amplitude [rad], speed [m/s]): the amplitude at which the planted foot's travel over
    a stance, over the stance's duration, is the gait's speed (the identity's walking speed times
    ``speed_factor``), so the pelvis passes over the foot at the speed it flies at (secant
    method); and the speed it gives."""
    cadence = identity.cadence_steps_per_s * gait.cadence_factor
    stance_s = 2 * gait.stance_fraction / cadence  # one leg's stance: beta of a stride (2 steps)
    target = identity.walk_speed_mps * gait.speed_factor

    def speed(a: float) -> float:
        return stance_travel_m(body, identity, a, gait) / stance_s

    hip = secant_amplitude(lambda a: speed(a) - target, 0.05, 5)
    return hip, speed(hip)
