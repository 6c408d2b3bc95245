"""CA-CFAR against its theory (false-alarm rate on exponential noise) and a brute-force average."""

import numpy as np
import pytest

from rfworld.learning.tracking.cfar import CfarConfig, ca_cfar, threshold_factor


@pytest.mark.parametrize("pfa", [1e-2, 1e-3])
def test_false_alarm_rate_on_exponential_noise_matches_the_design(pfa):
    rng = np.random.default_rng(0)
    noise = rng.exponential(2.5, (40, 96, 96))  # square-law noise, any scale
    got = ca_cfar(noise, CfarConfig((1, 1), (4, 4), pfa)).detected.mean()
    cells = noise.size
    assert abs(got - pfa) < 5 * np.sqrt(pfa / cells) + 0.05 * pfa


def test_edge_cells_keep_the_rate_with_their_own_training_count():
    rng = np.random.default_rng(1)
    noise = rng.exponential(1.0, (400, 24, 24))
    det = ca_cfar(noise, CfarConfig((1, 1), (3, 3), 1e-2)).detected
    corner = det[:, :2, :2].mean()  # cells with about a quarter of the training cells
    assert abs(corner - 1e-2) < 5 * np.sqrt(1e-2 / det[:, :2, :2].size)


def test_noise_estimate_is_the_mean_of_the_training_ring():
    rng = np.random.default_rng(2)
    p = rng.exponential(1.0, (17, 13))
    res = ca_cfar(p, CfarConfig((1, 2), (2, 1), 1e-3))
    for i, j in [(0, 0), (8, 6), (16, 12), (3, 11)]:
        ring = [
            p[r, c]
            for r in range(max(0, i - 3), min(17, i + 4))
            for c in range(max(0, j - 3), min(13, j + 4))
            if abs(r - i) > 1 or abs(c - j) > 2
        ]
        assert res.noise[i, j] == pytest.approx(np.mean(ring))
        assert res.threshold[i, j] == pytest.approx(
            threshold_factor(len(ring), 1e-3) * np.mean(ring)
        )


def test_a_target_20_db_over_the_noise_is_detected_and_its_neighbours_guarded():
    rng = np.random.default_rng(3)
    p = rng.exponential(1.0, (64, 64))
    p[30:32, 40:42] = 100.0  # a 2 x 2-cell target
    det = ca_cfar(p, CfarConfig((2, 2), (4, 4), 1e-4)).detected
    assert det[30:32, 40:42].all()
    assert det.sum() <= 4 + 5  # the target and at most a few false alarms


def test_bad_config_is_refused():
    for bad in (CfarConfig((-1, 0)), CfarConfig((1, 1), (0, 0)), CfarConfig(false_alarm_rate=1.0)):
        with pytest.raises(ValueError):
            ca_cfar(np.ones((8, 8)), bad)
    with pytest.raises(ValueError):
        ca_cfar(np.ones(8))
