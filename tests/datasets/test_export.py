"""HIBER and MMVR exports read back the way those datasets' loaders read them."""

import json
import re
from glob import glob
from pathlib import Path

import h5py
import numpy as np
import pytest

from rfworld.cli import export_main
from rfworld.datasets.export import HIBER_GRID, MMVR_GRIDS, TargetGrid, export_corpus, resample
from rfworld.datasets.schema import GridSpec


def test_resample_is_exact_for_linear_maps_and_marks_outside():
    src = GridSpec(("depth", "azimuth"), ((0.0, 4.0), (-2.0, 2.0)), (40, 32))
    d = (np.arange(40) + 0.5) * 0.1
    c = -2.0 + (np.arange(32) + 0.5) * 0.125
    maps = (3.0 * d[:, None] - 2.0 * c[None, :])[None]
    dst = TargetGrid((0.0, 6.0), (-3.0, 3.0), (60, 48))
    out = resample(maps, src, dst, outside=-1.0)[0]
    dd, cc = dst.centers_m()
    inner = (dd[:, None] > 0.05) & (dd[:, None] < 3.95) & (np.abs(cc[None, :]) < 1.9375)
    np.testing.assert_allclose(
        out[inner], (3.0 * dd[:, None] - 2.0 * cc[None, :])[inner], atol=1e-9
    )
    assert (out[dd > 4.0 + 0.05] == -1.0).all()


def _sequence(corpus: Path, sid: str) -> dict:
    manifest = json.loads((corpus / "manifest.json").read_text())
    entry = next(e for e in manifest["sequences"] if e["id"] == sid)
    with h5py.File(corpus / entry["file"], "r") as f:
        return {k: f[f"labels/{k}"][()] for k in ("keypoints", "boxes_horizontal")} | {
            "frames": entry["frames"]
        }


def test_hiber_layout(tiny_corpus, tmp_path):
    out = tmp_path / "hiber"
    n = export_corpus(tiny_corpus, "hiber", out, progress=False)
    manifest = json.loads((tiny_corpus / "manifest.json").read_text())
    assert n == len(manifest["sequences"])
    groups = sorted(glob(str(out / "*" / "*" / "ANNOTATIONS" / "3DPOSE" / "*.npy")))
    assert len(groups) == n
    for g in groups:
        g = Path(g)
        base, name = g.parents[2], g.stem
        pose3d = np.load(g)
        frames, persons = pose3d.shape[:2]
        assert pose3d.shape[2:] == (14, 3)
        assert np.load(base / "ANNOTATIONS" / "2DPOSE" / f"{name}.npy").shape == (
            frames,
            persons,
            14,
            2,
        )
        for view in ("HORIZONTAL", "VERTICAL"):
            boxes = np.load(base / "ANNOTATIONS" / "BOUNDINGBOX" / view / f"{name}.npy")
            assert boxes.shape == (frames, persons, 4)
            maps = sorted((base / f"{view}_HEATMAPS" / name).glob("*.npy"))
            assert len(maps) == frames
            hm = np.load(maps[0])
            assert hm.shape == (160, 200, 2) and hm.dtype == np.float64 and np.isfinite(hm).all()
    # Annotation frame f is radar frame 2 f: the keypoints are the corpus's even frames.
    first = Path(groups[0])
    seq_ids = [e["id"] for e in manifest["sequences"]]
    pose3d = np.load(first)
    matches = [
        s
        for s in seq_ids
        if _sequence(tiny_corpus, s)["keypoints"][::2][: len(pose3d)].shape == pose3d.shape
        and np.allclose(_sequence(tiny_corpus, s)["keypoints"][::2][: len(pose3d)], pose3d)
    ]
    assert len(matches) == 1
    # A horizontal box in HIBER pixels covers the same metres as in rfworld's grid.
    seq = _sequence(tiny_corpus, matches[0])
    src = GridSpec.from_dict(manifest["grids"]["horizontal"])
    b = np.load(first.parents[1] / "BOUNDINGBOX" / "HORIZONTAL" / f"{first.stem}.npy")[0, 0]
    (r0, _), (c0, _) = src.extent_m
    dr, dc = src.pixel_size_m()
    ours = seq["boxes_horizontal"][0, 0]
    step = 0.05
    assert b[0] * step - 5.0 == pytest.approx(c0 + ours[0] * dc, abs=1e-6)
    assert b[3] * step == pytest.approx(r0 + ours[3] * dr, abs=1e-6)
    assert HIBER_GRID.shape == (160, 200)


def test_mmvr_layout_reads_like_its_loader(tiny_corpus, tmp_path):
    out = tmp_path / "mmvr"
    export_corpus(tiny_corpus, "mmvr", out, progress=False)
    split = np.load(out / "data_split.npz", allow_pickle=True)["data_split_dict"][0]
    sessions = [s for part in split.values() for kind in part.values() for s in kind]
    assert sessions and all((out / s).is_dir() for s in sessions)
    metas = sorted(glob(str(out / sessions[0] / "*_meta.npz")))
    assert metas
    parent, file_id = Path(metas[0]).parent, Path(metas[0]).stem.split("_")[0]
    with np.load(parent / f"{file_id}_radar.npz") as radar:
        hori, vert = radar["hm_hori"], radar["hm_vert"]
    assert hori.shape == MMVR_GRIDS["horizontal"].shape == vert.shape == (256, 128)
    assert np.isnan(hori).any() and (hori[np.isfinite(hori)] >= 0).all()
    kp = np.load(parent / f"{file_id}_pose.npz")["kp"]
    assert kp.shape[1:] == (17, 3)
    with np.load(parent / f"{file_id}_bbox.npz") as bbox:
        for key in ("bbox_i", "bbox_hori", "bbox_vert"):
            assert bbox[key].shape == (len(kp), 4)
    mask = np.load(parent / f"{file_id}_mask.npz")["mask"]
    assert mask.shape == (len(kp), 480, 640)
    # Each present person's silhouette covers their image keypoints inside the image.
    present = kp[:, 0, 2] > 0
    assert present.any()
    for p in np.flatnonzero(present):
        inside = [(int(v), int(u)) for u, v, _ in kp[p] if 0 <= u < 640 and 0 <= v < 480]
        assert inside and all(mask[p][v, u] for v, u in inside)
    assert not mask[~present].any()
    # dDsS: days 1-9 only (the loader's normalisation table); the room is kept in meta.
    for s in sessions:
        day = int(re.match(r"P\d+/d(\d+)s\d+/000", s).group(1))
        room = int(np.load(sorted(glob(str(out / s / "*_meta.npz")))[0])["room_index"])
        assert 1 <= day <= 9 and day == room % 9 + 1


def test_export_refuses_a_foreign_directory(tiny_corpus, tmp_path, capsys):
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    rc = export_main([str(tiny_corpus), "--format", "hiber", "--out", str(other), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "not an rfworld hiber export" in err[0]
    assert sorted(p.name for p in other.iterdir()) == ["keep.txt"]


def test_hiber_silhouettes_cover_the_image_keypoints(tiny_corpus, tmp_path):
    out = tmp_path / "hiber"
    export_corpus(tiny_corpus, "hiber", out, progress=False, silhouettes=True)
    groups = sorted(glob(str(out / "*" / "*" / "ANNOTATIONS" / "2DPOSE" / "*.npy")))
    assert groups
    drawn = 0
    for g in groups:
        g = Path(g)
        pose2d = np.load(g)  # (frames, persons, 14, 2)
        files = sorted((g.parents[1] / "SILHOUETTE" / g.stem).glob("*.npy"))
        assert len(files) == len(pose2d)
        for f in (0, len(files) - 1):
            mask = np.load(files[f])
            assert mask.shape == (pose2d.shape[1], 1248, 1640) and mask.dtype == bool
            for p in range(pose2d.shape[1]):
                u, v = pose2d[f, p, :, 0], pose2d[f, p, :, 1]
                inside = (u >= 0) & (u < 1640) & (v >= 0) & (v < 1248)
                drawn += bool(mask[p].any())
                if mask[p].any():  # present people: their keypoints lie in their silhouette
                    assert (
                        inside.any() and mask[p][v[inside].astype(int), u[inside].astype(int)].all()
                    )
    assert drawn > 0
