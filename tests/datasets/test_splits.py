"""Splits of a planned 10-room, 30-subject corpus: disjoint where they must be, nested, seeded."""

import math

import pytest

from rfworld.datasets.splits import (
    LABELED_FRACTIONS,
    SPLIT_NAMES,
    check_splits,
    labeled_split_name,
    make_splits,
)
from rfworld.pipeline import CorpusConfig, plan_sequences

CFG = CorpusConfig(rooms=10, subjects=30, max_people=3, duration_s=60.0)


def _entries(cfg=CFG):
    return [
        {"id": p.sequence_id, "subjects": list(p.subjects), "room_index": p.room}
        for p in plan_sequences(cfg)
    ]


def test_plan_puts_every_subject_in_two_rooms_with_one_to_three_people():
    entries = _entries()
    rooms = {}
    for e in entries:
        assert 1 <= len(e["subjects"]) <= 3 and len(set(e["subjects"])) == len(e["subjects"])
        rooms.setdefault(e["subjects"][0], set()).add(e["room_index"])
    assert set(rooms) == set(range(30)) and all(len(r) >= 2 for r in rooms.values())
    assert {len(e["subjects"]) for e in entries} == {1, 2, 3}
    assert len({e["room_index"] for e in entries}) == 10


def test_minutes_per_subject_sets_the_sessions():
    cfg = CorpusConfig(rooms=3, subjects=2, duration_s=60.0, minutes_per_subject=5.0)
    assert cfg.sessions_per_subject == 5
    short = CorpusConfig(rooms=3, subjects=2, duration_s=60.0, minutes_per_subject=0.5)
    assert short.sessions_per_subject == 2  # at least two rooms per subject
    assert short.requested_sessions_per_subject == 1


def test_one_sequence_per_subject_is_raised_to_two_with_two_rooms_and_generate_says_so(
    monkeypatch, capsys
):
    assert CorpusConfig(rooms=1, sequences_per_subject=1).sessions_per_subject == 1
    raised = CorpusConfig(rooms=2, sequences_per_subject=1)
    assert (raised.requested_sessions_per_subject, raised.sessions_per_subject) == (1, 2)
    import rfworld.pipeline
    from rfworld.cli import generate_dataset_main

    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop

    monkeypatch.setattr(rfworld.pipeline, "generate_corpus", stop)
    for rooms, warned in (("2", True), ("1", False)):
        with pytest.raises(Stop):
            generate_dataset_main(["--rooms", rooms, "--sequences-per-subject", "1", "--out", "x"])
        err = capsys.readouterr().err
        assert ("warning: 2 sequences per subject, not the 1 asked for" in err) == warned


def test_splits_are_disjoint_nested_and_consistent():
    entries = _entries()
    splits = make_splits(entries, 30, 10, seed=0)
    assert set(splits) == set(SPLIT_NAMES)
    by_id = {e["id"]: e for e in entries}
    assert check_splits(splits, by_id, 30) == []

    def people(name):
        return {p for i in splits[name]["sequences"] for p in by_id[i]["subjects"]}

    def rooms(name):
        return {by_id[i]["room_index"] for i in splits[name]["sequences"]}

    assert not people("train") & people("test") and not people("val") & people("test")
    assert not rooms("cross_room_train") & rooms("cross_room_test")
    every = {i for g in ("train", "val", "test") for i in splits[g]["sequences"]}
    assert every == set(by_id)
    # Re-ID: query and gallery are the test identities' sessions, never the same session, and
    # every query identity has its other sessions in the gallery.
    q, g = splits["reid_query"], splits["reid_gallery"]
    assert not set(q["sequences"]) & set(g["sequences"])
    assert set(q["sequences"]) | set(g["sequences"]) == set(splits["test"]["sequences"])
    gallery_ids = {it["identity"] for it in g["items"]}
    primaries = {by_id[i]["subjects"][0] for i in q["sequences"]}
    assert primaries <= gallery_ids
    assert all(it["session"] == it["sequence"] for it in q["items"] + g["items"])
    # Labelled fractions: nested, seeded, ceil(f n) sequences each.
    train = splits["train"]["sequences"]
    subsets = [set(splits[labeled_split_name(f)]["sequences"]) for f in LABELED_FRACTIONS]
    for f, sub in zip(LABELED_FRACTIONS, subsets, strict=True):
        assert len(sub) == max(1, math.ceil(f * len(train)))
    assert subsets[0] <= subsets[1] <= subsets[2] <= set(train)
    assert make_splits(entries, 30, 10, seed=0) == splits
    assert make_splits(entries, 30, 10, seed=1) != splits


@pytest.mark.parametrize(
    "break_it, fault",
    [
        (lambda s, leak: s["test"]["sequences"].append(leak), "in both train and test"),
        (lambda s, leak: s["train_1pct"]["sequences"].append("nope"), "unknown sequences"),
        (
            lambda s, leak: s["reid_gallery"]["sequences"].append(s["reid_query"]["sequences"][0]),
            "share a session",
        ),
        (lambda s, leak: s.pop("cross_room_val"), "missing"),
    ],
)
def test_check_splits_names_each_fault(break_it, fault):
    entries = _entries()
    splits = make_splits(entries, 30, 10, seed=0)
    break_it(splits, splits["train"]["sequences"][0])
    faults = check_splits(splits, {e["id"]: e for e in entries}, 30)
    assert any(fault in f for f in faults), faults


def test_through_wall_share_of_rooms():
    from rfworld.pipeline import make_room

    def behind(share):
        cfg = CorpusConfig(rooms=10, subjects=2, through_wall=share)
        return [make_room(cfg, i).through_wall for i in range(10)]

    assert not any(behind(0.0)) and all(behind(1.0))
    mixed = behind(0.5)
    assert 0 < sum(mixed) < 10
    room = make_room(CorpusConfig(rooms=1, subjects=1, through_wall=1.0), 0)
    assert room.radar.position[1] < -0.3  # behind the wall at y = 0
