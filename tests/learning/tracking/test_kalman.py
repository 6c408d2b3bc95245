"""The constant-velocity Kalman filter against a batch least-squares fit and its own statistics."""

import numpy as np
import pytest

from rfworld.learning.tracking.kalman import KalmanState, MotionModel


def test_without_process_noise_the_filter_is_the_weighted_least_squares_line():
    # With q = 0 the filter's estimate after n detections is the weighted least-squares fit of a
    # straight line to them, the prior (the first detection, velocity spread v0) counted as data.
    rng = np.random.default_rng(0)
    model = MotionModel(dt_s=0.1, accel_psd=0.0, measurement_sigma_m=0.1, velocity_sigma_mps=2.0)
    t = np.arange(30) * model.dt_s
    truth = np.stack([1.0 + 0.8 * t, 3.0 - 0.5 * t], 1)
    z = truth + rng.normal(0, 0.1, truth.shape)
    kf = KalmanState.start(z[0], model)
    for k in range(1, len(z)):
        kf.predict(model)
        kf.update(z[k], model)
    # Batch: unknowns (x_n, v) at the last time; rows are the detections and the priors.
    tn = t[-1]
    for axis in range(2):
        a = np.stack([np.ones(len(t)), t - tn], 1) / 0.1
        b = z[:, axis] / 0.1
        # The prior: position z[0] at t0 (sigma 0.1) is already row 0; velocity 0 (sigma 2).
        a = np.vstack([a, [0.0, 1.0 / 2.0]])
        b = np.append(b, 0.0)
        want = np.linalg.lstsq(a, b, rcond=None)[0]
        assert kf.mean[axis] == pytest.approx(want[0], abs=1e-9)
        assert kf.mean[axis + 2] == pytest.approx(want[1], abs=1e-9)


def test_normalised_innovations_are_chi_square_on_a_manoeuvring_target():
    # A target driven by the model's own white-noise acceleration: the squared Mahalanobis
    # distances of the innovations average 2 (two degrees of freedom) when the filter is right.
    rng = np.random.default_rng(1)
    model = MotionModel(dt_s=1 / 30, accel_psd=1.0, measurement_sigma_m=0.12)
    f, q = model.transition, model.process_noise
    x = np.array([0.0, 3.0, 0.5, 0.0])
    kf = KalmanState.start(x[:2] + rng.normal(0, 0.12, 2), model)
    nis = []
    for _ in range(3000):
        x = f @ x + rng.multivariate_normal(np.zeros(4), q)
        kf.predict(model)
        z = x[:2] + rng.normal(0, 0.12, 2)
        nis.append(kf.mahalanobis2(z, model))
        kf.update(z, model)
    assert np.mean(nis[100:]) == pytest.approx(2.0, rel=0.1)
    assert np.allclose(kf.cov, kf.cov.T) and np.all(np.linalg.eigvalsh(kf.cov) > 0)


def test_the_filter_is_closer_to_the_path_than_the_detections():
    rng = np.random.default_rng(2)
    model = MotionModel(dt_s=1 / 30, accel_psd=0.5, measurement_sigma_m=0.15)
    t = np.arange(300) / 30
    truth = np.stack([np.cos(0.3 * t) * 2, 3 + np.sin(0.3 * t) * 2], 1)  # a slow arc at 0.6 m/s
    z = truth + rng.normal(0, 0.15, truth.shape)
    kf = KalmanState.start(z[0], model)
    est, speed = [kf.position_m.copy()], []
    for k in range(1, len(t)):
        kf.predict(model)
        kf.update(z[k], model)
        est.append(kf.position_m.copy())
        speed.append(kf.speed_mps)
    err_kf = np.linalg.norm(np.array(est)[60:] - truth[60:], axis=1).mean()
    err_raw = np.linalg.norm(z[60:] - truth[60:], axis=1).mean()
    assert err_kf < 0.5 * err_raw
    assert np.mean(speed[60:]) == pytest.approx(0.6, abs=0.15)


def test_bad_model_is_refused():
    with pytest.raises(ValueError):
        MotionModel(dt_s=0.0).validated()
    with pytest.raises(ValueError):
        MotionModel(dt_s=0.1, accel_psd=-1.0).validated()
