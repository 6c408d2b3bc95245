"""Writer, reader, validation and determinism on a tiny generated corpus."""

import json
import shutil

import h5py
import numpy as np
import torch

from rfworld.datasets import validate_corpus
from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.schema import KEYPOINT_NAMES, SCHEMA_VERSION, GridSpec, read_manifest
from rfworld.pipeline import generate_corpus

from ..conftest import TINY


def test_manifest_matches_schema_v1(tiny_corpus):
    m = read_manifest(tiny_corpus)
    assert m["schema_version"] == SCHEMA_VERSION and m["complete"]
    for key in (
        "generator",
        "config",
        "seed",
        "radar",
        "grids",
        "keypoint_names",
        "skeleton_edges",
        "action_classes",
        "identities",
        "rooms",
        "sequences",
    ):
        assert key in m, key
    assert m["keypoint_names"] == list(KEYPOINT_NAMES)
    assert "start_frequency_hz" in m["radar"] and "bandwidth_hz" in m["radar"]
    assert set(m["grids"]) == {"horizontal", "vertical"}
    assert (m["render"]["body_rays_azimuth"], m["render"]["body_rays_elevation"]) == (16, 16)
    assert len(m["sequences"]) == 6  # 3 subjects x 2 sessions, each in both rooms
    for e in m["sequences"]:
        assert {"file", "sha256", "frames", "fps", "room", "subjects"} <= set(e)
        with h5py.File(tiny_corpus / e["file"]) as f:
            t = e["frames"]
            assert f["radar/horizontal"].shape == (t, *m["grids"]["horizontal"]["shape"])
            assert f["radar/vertical"].shape == (t, *m["grids"]["vertical"]["shape"])
            assert "units" in f["radar/horizontal"].attrs
            assert f["labels/keypoints"].shape == (t, 1, 14, 3)
            assert f["labels/present"].dtype == bool
            assert f["labels/actions"].shape[1] == 4
            assert {"fps", "room", "seed"} <= set(f.attrs)
    for split in ("train", "val", "test"):
        assert (tiny_corpus / "splits" / f"{split}.json").is_file()


def test_validation_passes_then_catches_corruption(tiny_corpus, tmp_path):
    assert validate_corpus(tiny_corpus).ok
    broken = tmp_path / "broken"
    shutil.copytree(tiny_corpus, broken)
    entry = read_manifest(broken)["sequences"][0]
    with open(broken / entry["file"], "r+b") as f:
        f.seek(-100, 2)
        flipped = bytes(b ^ 0xFF for b in f.read(50))
        f.seek(-100, 2)
        f.write(flipped)
    report = validate_corpus(broken)
    assert not report.ok and any("sha256" in line for line in report.faults)


def test_same_seed_gives_identical_sequence_files(tiny_corpus, tmp_path):
    again = tmp_path / "again"
    generate_corpus(again, TINY, progress=False)
    for e in read_manifest(tiny_corpus)["sequences"]:
        assert (tiny_corpus / e["file"]).read_bytes() == (again / e["file"]).read_bytes()


def test_resume_regenerates_only_missing_or_corrupt_sequences(tiny_corpus, tmp_path):
    corpus = tmp_path / "resume"
    shutil.copytree(tiny_corpus, corpus)
    m = read_manifest(corpus)
    first, second = m["sequences"][0], m["sequences"][1]
    (corpus / first["file"]).unlink()
    with open(corpus / second["file"], "r+b") as f:
        f.write(b"junk")
    untouched = corpus / m["sequences"][2]["file"]
    mtime = untouched.stat().st_mtime_ns
    generate_corpus(corpus, TINY, progress=False)
    assert untouched.stat().st_mtime_ns == mtime
    assert validate_corpus(corpus).ok
    for e in m["sequences"]:
        assert (corpus / e["file"]).read_bytes() == (tiny_corpus / e["file"]).read_bytes()


def test_reader_yields_clips_with_labels(tiny_corpus):
    ds = RadarClipDataset(tiny_corpus, "train", clip_len=20, stride=10)
    m = read_manifest(tiny_corpus)
    item = ds[len(ds) - 1]
    assert item["horizontal"].shape == (20, *m["grids"]["horizontal"]["shape"])
    assert item["vertical"].shape == (20, *m["grids"]["vertical"]["shape"])
    assert item["keypoints"].shape == (20, 1, 14, 3)
    assert item["boxes_horizontal"].shape == (20, 1, 4)
    assert (item["actions"] >= 0).all()
    seq = ds.sequence_ids[item["sequence"]]
    entry = next(e for e in m["sequences"] if e["id"] == seq)
    with h5py.File(tiny_corpus / entry["file"]) as f:
        s = item["start"]
        np.testing.assert_array_equal(item["horizontal"].numpy(), f["radar/horizontal"][s : s + 20])


def test_boxes_contain_the_projected_keypoints(tiny_corpus):
    from rfworld.datasets.preview import project_keypoints

    m = read_manifest(tiny_corpus)
    e = m["sequences"][0]
    with h5py.File(tiny_corpus / e["file"]) as f:
        kp = f["labels/keypoints"][()]
        for view in ("horizontal", "vertical"):
            uv = project_keypoints(view, GridSpec.from_dict(m["grids"][view]), kp)
            box = f[f"labels/boxes_{view}"][()]
            assert (uv[..., 0] >= box[..., None, 0]).all() and (
                uv[..., 0] <= box[..., None, 2]
            ).all()
            assert (uv[..., 1] >= box[..., None, 1]).all() and (
                uv[..., 1] <= box[..., None, 3]
            ).all()
    assert json.loads((tiny_corpus / "splits" / "test.json").read_text())["sequences"]


def test_reader_cuts_clips_from_kept_labels_as_from_the_file(tiny_corpus, monkeypatch):
    """Labels sliced from the sequences kept in memory equal the file's, whatever was evicted:
    with room for one sequence only, reading across sequences evicts at every switch."""
    import rfworld.datasets.reader as reader

    monkeypatch.setattr(reader, "LABEL_CACHE_BYTES", 1)
    ds = RadarClipDataset(tiny_corpus, "train", clip_len=5, stride=5, max_people=2)
    order = np.random.default_rng(0).permutation(len(ds))
    m = read_manifest(tiny_corpus)
    files = {e["id"]: e["file"] for e in m["sequences"]}
    for k in order:
        item = ds[int(k)]
        assert len(ds._labels) == 1
        s, p = slice(item["start"], item["start"] + 5), len(item["person_ids"])
        with h5py.File(tiny_corpus / files[ds.sequence_ids[item["sequence"]]]) as f:
            lab, n = f["labels"], min(p, f["labels/person_ids"].shape[0])
            np.testing.assert_array_equal(item["keypoints"][:, :n], lab["keypoints"][s, :n])
            np.testing.assert_array_equal(item["present"][:, :n], lab["present"][s, :n])
            np.testing.assert_array_equal(
                item["boxes_vertical"][:, :n], lab["boxes_vertical"][s, :n]
            )
            np.testing.assert_array_equal(item["person_ids"][:n], lab["person_ids"][:n])
            np.testing.assert_array_equal(item["vertical"], f["radar/vertical"][s])
            for person, cls, a, b in lab["actions"][()]:
                lo, hi = max(a, s.start), min(b, s.stop)
                if person < n and lo < hi:
                    assert (item["actions"][lo - s.start : hi - s.start, person] == cls).all()


def test_reader_gives_the_same_clips_through_dataloader_workers(tiny_corpus):
    """Each worker process opens its own HDF5 handles; the batches match in-process reading."""
    from torch.utils.data import DataLoader

    ds = RadarClipDataset(tiny_corpus, "train", clip_len=20, stride=10)
    ds[0]  # a handle opened in the parent must not leak into the workers
    one = list(DataLoader(ds, batch_size=2, num_workers=0))
    two = list(DataLoader(ds, batch_size=2, num_workers=2))
    assert len(one) == len(two)
    for a, b in zip(one, two, strict=True):
        for key in ("horizontal", "vertical", "keypoints", "boxes_horizontal", "actions"):
            assert torch.equal(a[key], b[key])


def test_grid_pixel_centres_map_to_the_middle_of_their_pixels():
    grid = GridSpec(("depth", "elevation"), ((0.0, 8.0), (-1.6, 2.0)), (96, 48))
    rows, cols = grid.centers_m()
    r, c = grid.to_pixel(rows, cols)
    np.testing.assert_allclose(r, np.arange(96) + 0.5)
    np.testing.assert_allclose(c, np.arange(48) + 0.5)


def test_a_shifted_clip_is_the_clip_read_from_the_moved_start_kept_inside_its_sequence(
    tiny_corpus,
):
    ds = RadarClipDataset(tiny_corpus, "train", clip_len=20, stride=20)
    frames = {e["id"]: e["frames"] for e in read_manifest(tiny_corpus)["sequences"]}
    last = frames[ds.clips[1].sequence_id] - 20
    for shift, start in ((3, ds.clips[1].start + 3), (-100, 0), (100, last)):
        moved = ds[(1, shift)]
        assert moved["start"] == start
        plain = RadarClipDataset(tiny_corpus, "train", clip_len=20, stride=1)
        same = next(k for k, c in enumerate(plain.clips)
                    if (c.sequence_id, c.start) == (ds.clips[1].sequence_id, start))  # fmt: skip
        for key in ("horizontal", "keypoints", "boxes_vertical", "actions"):
            np.testing.assert_array_equal(moved[key].numpy(), plain[same][key].numpy())
