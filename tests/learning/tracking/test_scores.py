"""py-motmetrics scores of hand-made tracks whose MOTA, IDF1 and switches are known."""

import numpy as np
import pytest

from rfworld.learning.tracking.scores import mot_scores, mot_scores_by_group


def _truth(frames=60):
    t = np.arange(frames) / 30.0
    pelvis = np.stack(
        [np.stack([t, np.full_like(t, 3.0), np.zeros_like(t)], 1),
         np.stack([-t, np.full_like(t, 5.0), np.zeros_like(t)], 1)], 1,
    )  # fmt: skip
    return pelvis, np.ones((frames, 2), bool)


def test_perfect_tracks_score_one_and_motp_is_the_offset():
    pelvis, present = _truth()
    centers = pelvis + np.array([0.1, 0.0, 0.0])
    ids = np.tile(np.array([[7, 9]]), (60, 1))
    s = mot_scores([(pelvis, present, centers, np.ones((60, 2), bool), ids)], fps=30.0)
    assert (s.mota, s.idf1, s.id_switches) == (1.0, 1.0, 0)
    assert s.motp_m == pytest.approx(0.1)
    assert s.person_frames == 120 and s.sequences == 1


def test_a_swap_of_identities_halfway_is_two_switches():
    pelvis, present = _truth()
    ids = np.tile(np.array([[7, 9]]), (60, 1))
    ids[30:] = [9, 7]  # from frame 30 each track id follows the other person
    s = mot_scores([(pelvis, present, pelvis.copy(), np.ones((60, 2), bool), ids)], fps=30.0)
    assert s.id_switches == 2
    assert s.mota == pytest.approx(1 - 2 / 120)
    assert s.id_switches_per_minute == pytest.approx(2 / (60 / 30 / 60))
    assert s.idf1 == pytest.approx(0.5)


def test_misses_and_a_far_track_count_against_mota():
    pelvis, present = _truth()
    centers = pelvis.copy()
    active = np.ones((60, 2), bool)
    active[:, 1] = False  # the second person is never tracked ...
    centers[:20, 0] += [2.0, 0.0, 0.0]  # ... and the first track is 2 m off for 20 frames
    ids = np.tile(np.array([[7, 9]]), (60, 1))
    s = mot_scores([(pelvis, present, centers, active, ids)], fps=30.0)
    # Misses: 60 (second) + 20 (first, too far); false tracks: 20; no switch.
    assert s.mota == pytest.approx(1 - (80 + 20) / 120)


def test_no_sequence_is_refused():
    with pytest.raises(ValueError):
        mot_scores([], fps=30.0)


def test_groups_score_as_their_sequences_alone():
    pelvis, present = _truth()
    ids = np.tile(np.array([[7, 9]]), (60, 1))
    swapped = ids.copy()
    swapped[30:] = [9, 7]
    far = pelvis.copy()
    far[:20, 0] += [2.0, 0.0, 0.0]
    seqs = [
        (pelvis, present, pelvis.copy(), np.ones((60, 2), bool), ids),
        (pelvis, present, pelvis.copy(), np.ones((60, 2), bool), swapped),
        (pelvis, present, far, np.ones((60, 2), bool), ids),
    ]
    groups = {"all": [0, 1, 2], "a": [0], "bc": [1, 2]}
    got = mot_scores_by_group(seqs, 30.0, groups)
    for name, pick in groups.items():
        assert got[name] == mot_scores([seqs[i] for i in pick], fps=30.0)
    with pytest.raises(ValueError):
        mot_scores_by_group(seqs, 30.0, {"none": []})
