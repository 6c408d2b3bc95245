"""Precomputed (tracker) boxes in the reader: slot order for label-free use, or each labelled
person's matched track, against brute force and hand cases."""

import itertools

import numpy as np

from rfworld.datasets.reader import RadarClipDataset, match_tracks_to_people


def test_matching_hand_cases():
    # Frame 0: two people, tracks listed in the other order; frame 1: track 1 inactive, so both
    # people compete for track 0 and the nearer one gets it; frame 2: person 1 absent.
    centers = np.array(
        [
            [[2.0, 0, 0], [0.0, 0, 0], [9.0, 9, 9]],
            [[0.1, 0, 0], [2.0, 0, 0], [9.0, 9, 9]],
            [[2.0, 0, 0], [0.0, 0, 0], [9.0, 9, 9]],
        ]
    )
    active = np.array([[1, 1, 0], [1, 0, 0], [1, 1, 1]], bool)
    pelvis = np.array([[[0.0, 0, 0], [2.0, 0, 0]]] * 3)
    present = np.array([[1, 1], [1, 1], [1, 0]], bool)
    slot = match_tracks_to_people(centers, active, pelvis, present)
    np.testing.assert_array_equal(slot, [[1, 0], [0, -1], [1, -1]])


def test_matching_minimises_the_summed_distance(seed=0):
    rng = np.random.default_rng(seed)
    t, s, p = 200, 3, 3
    centers = rng.uniform(0, 4, (t, s, 3))
    active = rng.random((t, s)) < 0.8
    pelvis = rng.uniform(0, 4, (t, p, 3))
    present = rng.random((t, p)) < 0.8
    slot = match_tracks_to_people(centers, active, pelvis, present)
    for f in range(t):
        people = list(np.flatnonzero(present[f]))
        tracks = list(np.flatnonzero(active[f]))
        k = min(len(people), len(tracks))
        best = np.inf  # brute force: every k-subset of people onto k distinct active tracks
        for who in itertools.combinations(people, k):
            for where in itertools.permutations(tracks, k):
                d = sum(
                    np.linalg.norm(pelvis[f, a] - centers[f, b])
                    for a, b in zip(who, where, strict=True)
                )
                best = min(best, d)
        got = [(a, slot[f, a]) for a in people if slot[f, a] >= 0]
        assert len(got) == k and len({b for _, b in got}) == k
        assert all(active[f, b] for _, b in got)
        total = sum(np.linalg.norm(pelvis[f, a] - centers[f, b]) for a, b in got)
        assert total <= best + 1e-9


def test_reader_pairs_labels_with_the_matched_track(tiny_corpus, tmp_path):
    """Boxes written in reversed slot order with their centres: slot order gives them back as
    written, matching gives each person the box of the track at their pelvis."""
    ds = RadarClipDataset(tiny_corpus, "train", clip_len=20, stride=20, max_people=2)
    names = list(ds.manifest["keypoint_names"])
    hips = [names.index("r_hip"), names.index("l_hip")]
    for sid in ds.sequence_ids:
        f = ds._file(next(c.file for c in ds.clips if c.sequence_id == sid))
        lab = f["labels"]
        pelvis = lab["keypoints"][()][:, :, hips].mean(axis=2)
        present = lab["present"][()]
        bh, bv = lab["boxes_horizontal"][()], lab["boxes_vertical"][()]
        people = bh.shape[1]
        rev = slice(None, None, -1)
        np.savez(
            tmp_path / f"{sid}.npz",
            boxes_horizontal=np.concatenate([np.zeros_like(bh[:, :1]), bh[:, rev]], axis=1),
            boxes_vertical=np.concatenate([np.zeros_like(bv[:, :1]), bv[:, rev]], axis=1),
            centers_m=np.concatenate([np.full_like(pelvis[:, :1], 50.0), pelvis[:, rev]], axis=1),
            active=np.concatenate([np.ones_like(present[:, :1]), present[:, rev]], axis=1),
        )
        assert people >= 1
    matched = RadarClipDataset(
        tiny_corpus, "train", 20, 20, max_people=2, boxes_dir=tmp_path, match_people=True
    )
    slots = RadarClipDataset(tiny_corpus, "train", 20, 20, max_people=2, boxes_dir=tmp_path)
    truth = RadarClipDataset(tiny_corpus, "train", 20, 20, max_people=2)
    for k in range(len(truth)):
        a, b, c = matched[k], slots[k], truth[k]
        on = a["present"].numpy()
        for view in ("boxes_horizontal", "boxes_vertical"):
            np.testing.assert_array_equal(a[view].numpy()[on], c[view].numpy()[on])
            assert (b[view].numpy()[:, 0] == 0).all()  # slot 0 as written: the decoy's zeros


def test_person_keypoints_are_the_present_person_frames_of_the_clips(tiny_corpus):
    """The labels-only reader gives the keypoints the clip dataset gives where people are present."""
    import torch

    from rfworld.datasets.reader import person_keypoints
    from rfworld.datasets.schema import read_split

    ids = read_split(tiny_corpus, "train")
    ds = RadarClipDataset(tiny_corpus, "train", clip_len=45, max_people=1)
    clips = [ds[k] for k in range(len(ds))]
    expected = torch.cat([c["keypoints"][c["present"]] for c in clips]).numpy()
    got = person_keypoints(tiny_corpus, ids, max_people=1)
    assert got.shape == expected.shape and len(got) > 0
    np.testing.assert_array_equal(got, expected)
