"""Vital signs: rates and depths against the profile they were drawn from, the breath's shape,
sighs and apnoea at their rates, exertion, and the published ranges of drawn identities."""

import numpy as np
import pytest

from rfworld.errors import InputError
from rfworld.sim import draw_identity
from rfworld.sim.vitals import (
    APNOEA_S,
    BREATH_DEPTH_RANGE_M,
    BREATHING_RATE_RANGE_BPM,
    EVENT_APNOEA,
    EVENT_SIGH,
    HEART_RATE_RANGE_BPM,
    INSPIRATION_SHARE,
    VitalProfile,
    beat_wave,
    breath_wave,
    simulate_vitals,
)


def _peak_bpm(x: np.ndarray, fps: float, lo: float, hi: float) -> float:
    f = np.fft.rfftfreq(len(x), 1 / fps) * 60
    p = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)))) ** 2
    return float(f[np.argmax(np.where((f >= lo) & (f <= hi), p, 0))])


def test_breath_wave_is_smooth_and_breathes_in_for_its_share():
    u = np.linspace(0, 2, 20001)
    w = breath_wave(u)
    assert w.min() >= 0 and w.max() <= 1
    assert u[np.argmax(w[:10000])] == pytest.approx(INSPIRATION_SHARE, abs=1e-3)
    slope = np.diff(w) / np.diff(u)
    assert np.abs(np.diff(slope)).max() < 0.05  # no kink at the joins (C1)
    assert beat_wave(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 1.0, 0.0])


def test_resting_rates_and_depth_follow_the_profile():
    profile = VitalProfile(breathing_rate_bpm=14.0, heart_rate_bpm=72.0, sigh_rate_per_h=0.0)
    fps = 10.0
    v = simulate_vitals(profile, ["stand"] * 6000, fps, seed=1)
    assert v.breathing_rate_bpm.mean() == pytest.approx(14.0, abs=0.6)
    assert v.heart_rate_bpm.mean() == pytest.approx(72.0, abs=3.0)
    assert _peak_bpm(v.chest_m, fps, 6, 40) == pytest.approx(14.0, abs=1.0)
    assert _peak_bpm(v.chest_m, fps, 50, 120) == pytest.approx(72.0, abs=3.0)
    swing = np.percentile(v.abdomen_m, 99.5) - v.abdomen_m.min()
    assert swing == pytest.approx(profile.breath_depth_m * profile.abdomen_ratio, rel=0.1)
    assert v.chest_m.min() >= 0 and (v.event == 0).all()


def test_sighs_come_at_their_rate_deeper_than_breaths():
    profile = VitalProfile(sigh_rate_per_h=12.0)
    fps, hours = 2.0, 10
    v = simulate_vitals(profile, ["sit"] * int(hours * 3600 * fps), fps, seed=2)
    sigh = v.event == EVENT_SIGH
    starts = int((np.diff(sigh.astype(int)) == 1).sum())
    assert starts == pytest.approx(12 * hours, rel=0.3)
    assert v.abdomen_m[sigh].max() > 1.8 * v.abdomen_m[~sigh].max()


def test_apnoea_only_lying_and_at_least_ten_seconds():
    profile = VitalProfile(apnoea_rate_per_h=300.0, sigh_rate_per_h=0.0)
    fps = 5.0
    standing = simulate_vitals(profile, ["stand"] * 3000, fps, seed=3)
    assert not (standing.event == EVENT_APNOEA).any()
    lying = simulate_vitals(profile, ["lie"] * 3000, fps, seed=3)
    pause = (lying.event == EVENT_APNOEA).astype(int)
    edges = np.diff(np.concatenate([[0], pause, [0]]))
    lengths = (np.nonzero(edges == -1)[0] - np.nonzero(edges == 1)[0]) / fps
    assert len(lengths) >= 2
    assert lengths[:-1].min() >= APNOEA_S[0] - 1 / fps and lengths.max() <= APNOEA_S[1]
    assert (lying.breathing_rate_bpm[pause == 1] == 0).all()
    assert np.ptp(lying.abdomen_m[pause == 1]) == 0  # the lungs rest
    assert np.ptp(lying.chest_m[pause == 1]) > 0  # the heart does not


def test_exertion_raises_the_rates_and_they_recover():
    profile = VitalProfile(sigh_rate_per_h=0.0)
    fps = 5.0
    labels = ["jog"] * int(180 * fps) + ["stand"] * int(180 * fps)
    v = simulate_vitals(profile, labels, fps, seed=4)
    rest = simulate_vitals(profile, ["stand"] * len(labels), fps, seed=4)
    end_jog = int(180 * fps) - 1
    assert v.breathing_rate_bpm[end_jog] > 1.6 * rest.breathing_rate_bpm[end_jog]
    assert v.heart_rate_bpm[end_jog] > 1.4 * rest.heart_rate_bpm[end_jog]
    assert v.heart_rate_bpm[-1] < v.heart_rate_bpm[end_jog] - 20


def test_no_frames_is_an_input_error():
    with pytest.raises(InputError, match="frames"):
        simulate_vitals(VitalProfile(), [], 10.0, 0)


def test_identities_draw_vitals_from_the_published_ranges():
    profiles = [draw_identity(i, 0).vitals for i in range(300)]
    rates = np.array([p.breathing_rate_bpm for p in profiles])
    assert BREATHING_RATE_RANGE_BPM[0] <= rates.min() and rates.max() <= BREATHING_RATE_RANGE_BPM[1]
    depth = np.array([p.breath_depth_m for p in profiles])
    assert BREATH_DEPTH_RANGE_M[0] <= depth.min() and depth.max() <= BREATH_DEPTH_RANGE_M[1]
    hr = np.array([p.heart_rate_bpm for p in profiles])
    assert HEART_RATE_RANGE_BPM[0] <= hr.min() and hr.max() <= HEART_RATE_RANGE_BPM[1]
    assert len(set(rates.tolist())) > 250  # people differ
    assert 0 < sum(p.apnoea_rate_per_h > 0 for p in profiles) < 60
    assert draw_identity(7, 3) == draw_identity(7, 3)
