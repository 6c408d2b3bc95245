"""Identities: seeded, stable records of a person's body and gait."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rfworld.errors import InputError
from rfworld.sim.humanoid import BodyShape
from rfworld.sim.vitals import VitalProfile, draw_vital_profile

STATURE_DRAW_RANGE_M = (1.50, 1.95)
"""Statures [m] identities are drawn from."""


@dataclass(frozen=True)
class Identity:
    """One person.

    Attributes:
      identity_id: corpus-wide id (>= 0).
      stature_m: standing height [m].
      walk_speed_mps: preferred walking speed [m/s].
      cadence_steps_per_s: steps per second while walking [1/s].
      arm_swing_rad: peak shoulder flexion while walking [rad].
      shape: body proportions (segment lengths, widths, girths).
      posture_lean_rad: forward lean of the trunk at the lower back [rad].
      clothing_reflectivity: factor on the body's reflection amplitude [1] (clothing, skin).
      vitals: resting breathing and heartbeat.
    """

    identity_id: int
    stature_m: float
    walk_speed_mps: float
    cadence_steps_per_s: float
    arm_swing_rad: float
    shape: BodyShape = BodyShape()
    posture_lean_rad: float = 0.0
    clothing_reflectivity: float = 1.0
    vitals: VitalProfile = VitalProfile()

    def to_dict(self) -> dict:
        return asdict(self)


def draw_identity(identity_id: int, corpus_seed: int) -> Identity:
    """The identity with this id under this corpus seed: the same arguments give the same person.

    Raises:
      InputError: negative id.
    """
    if identity_id < 0:
        raise InputError(f"identity id must be >= 0 (got {identity_id})")
    rng = np.random.default_rng([int(corpus_seed), 7919, int(identity_id)])
    lo, hi = STATURE_DRAW_RANGE_M
    stature = float(rng.uniform(lo, hi))
    # Taller people walk a little faster with slightly lower cadence (stride scales with leg length).
    speed = float(np.clip(rng.normal(1.15 + 0.6 * (stature - 1.72), 0.12), 0.8, 1.6))
    cadence = float(np.clip(rng.normal(1.85 - 0.4 * (stature - 1.72), 0.08), 1.5, 2.2))
    arm_swing = round(float(rng.uniform(0.15, 0.45)), 4)

    def factor(sd: float, lo: float, hi: float) -> float:
        return round(float(np.clip(rng.normal(1.0, sd), lo, hi)), 4)

    shape = BodyShape(
        thigh=factor(0.04, 0.9, 1.1),
        shank=factor(0.04, 0.9, 1.1),
        upper_arm=factor(0.04, 0.9, 1.1),
        forearm=factor(0.04, 0.9, 1.1),
        torso=factor(0.04, 0.9, 1.1),
        shoulder_width=factor(0.05, 0.88, 1.12),
        hip_width=factor(0.05, 0.88, 1.12),
        limb_girth=factor(0.08, 0.8, 1.25),
        torso_girth=factor(0.1, 0.8, 1.3),
    )
    return Identity(
        identity_id=int(identity_id),
        stature_m=round(stature, 4),
        walk_speed_mps=round(speed, 4),
        cadence_steps_per_s=round(cadence, 4),
        arm_swing_rad=arm_swing,
        shape=shape,
        posture_lean_rad=round(float(rng.uniform(-0.03, 0.12)), 4),
        clothing_reflectivity=round(float(rng.uniform(0.6, 1.0)), 4),
        # Its own stream: adding vital signs left every earlier draw of an identity as it was.
        vitals=draw_vital_profile(
            np.random.default_rng([int(corpus_seed), 7919, int(identity_id), 1])
        ),
    )
