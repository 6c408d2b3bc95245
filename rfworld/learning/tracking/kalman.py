"""A constant-velocity Kalman filter on the floor plane (state x, y [m], vx, vy [m/s], radar frame).

The process noise is the discretised white-noise acceleration of spectral density ``q``
(Bar-Shalom, Li & Kirubarajan, "Estimation with Applications to Tracking and Navigation",
section 6.2.2); measurements are positions with an isotropic standard deviation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
"""Measurement matrix: the position part of the state."""


@dataclass(frozen=True)
class MotionModel:
    """The filter's models.

    Attributes:
      dt_s: time between frames [s].
      accel_psd: white-noise acceleration spectral density q [m^2/s^3] (a person walking and
        turning: about 1).
      measurement_sigma_m: standard deviation of one detection's position [m].
      velocity_sigma_mps: prior standard deviation of a new track's velocity [m/s].
    """

    dt_s: float
    accel_psd: float = 1.0
    measurement_sigma_m: float = 0.15
    velocity_sigma_mps: float = 1.0

    def validated(self) -> MotionModel:
        """Raises ValueError for a non-positive setting (``accel_psd`` may be 0)."""
        if not (self.dt_s > 0 and self.measurement_sigma_m > 0 and self.velocity_sigma_mps > 0):
            raise ValueError(f"motion model: dt_s and the sigmas must be > 0 (got {self})")
        if self.accel_psd < 0:
            raise ValueError(f"motion model: accel_psd must be >= 0 (got {self.accel_psd})")
        return self

    # The matrices are built once per model (a frame's predict and update read them) and
    # handed out read-only.
    @cached_property
    def transition(self) -> np.ndarray:
        """F [4, 4]: positions advance by velocity x dt."""
        f = np.eye(4)
        f[0, 2] = f[1, 3] = self.dt_s
        return _frozen(f)

    @cached_property
    def process_noise(self) -> np.ndarray:
        """Q [4, 4] of the white-noise acceleration over one step."""
        dt, q = self.dt_s, self.accel_psd
        block = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        out = np.zeros((4, 4))
        for axis in range(2):
            idx = np.ix_([axis, axis + 2], [axis, axis + 2])
            out[idx] = block
        return _frozen(out)

    @cached_property
    def measurement_noise(self) -> np.ndarray:
        """R [2, 2]."""
        return _frozen(np.eye(2) * self.measurement_sigma_m**2)


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass
class KalmanState:
    """One track's estimate: ``mean`` [4] (x, y, vx, vy) and ``cov`` [4, 4]."""

    mean: np.ndarray
    cov: np.ndarray

    @classmethod
    def start(cls, position_m: np.ndarray, model: MotionModel) -> KalmanState:
        """A new track at a detection, velocity unknown (zero mean, the prior's spread)."""
        mean = np.array([position_m[0], position_m[1], 0.0, 0.0])
        var = [model.measurement_sigma_m**2] * 2 + [model.velocity_sigma_mps**2] * 2
        return cls(mean, np.diag(var))

    def predict(self, model: MotionModel) -> None:
        f = model.transition
        self.mean = f @ self.mean
        self.cov = f @ self.cov @ f.T + model.process_noise

    def innovation(
        self, position_m: np.ndarray, model: MotionModel
    ) -> tuple[np.ndarray, np.ndarray]:
        """(y [2], S [2, 2]): the measurement's residual and its covariance."""
        return np.asarray(
            position_m[:2]
        ) - H @ self.mean, H @ self.cov @ H.T + model.measurement_noise

    def mahalanobis2(self, position_m: np.ndarray, model: MotionModel) -> float:
        """Squared Mahalanobis distance of a measurement (chi-square, 2 degrees of freedom)."""
        return float(self.mahalanobis2_many(np.asarray(position_m)[None], model)[0])

    def mahalanobis2_many(self, positions_m: np.ndarray, model: MotionModel) -> np.ndarray:
        """``mahalanobis2`` of each of several measurements [K, 2] at once: [K]."""
        y = np.asarray(positions_m, np.float64)[:, :2] - H @ self.mean
        s = H @ self.cov @ H.T + model.measurement_noise
        return np.einsum("ki,ij,kj->k", y, np.linalg.inv(s), y)

    def update(self, position_m: np.ndarray, model: MotionModel) -> None:
        """The Kalman update with one measured position (Joseph form: the covariance stays
        symmetric and positive)."""
        y, s = self.innovation(position_m, model)
        gain = self.cov @ H.T @ np.linalg.inv(s)
        self.mean = self.mean + gain @ y
        i_kh = np.eye(4) - gain @ H
        self.cov = i_kh @ self.cov @ i_kh.T + gain @ model.measurement_noise @ gain.T

    @property
    def position_m(self) -> np.ndarray:
        return self.mean[:2]

    @property
    def speed_mps(self) -> float:
        return float(np.hypot(*self.mean[2:]))
