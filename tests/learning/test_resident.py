"""Heatmaps held in device memory: the batches they make are the reader's bit for bit, for both
storages, and training on them is training on the files."""

from __future__ import annotations

import shutil

import h5py
import pytest
import torch
from torch.utils.data import default_collate

from rfworld.datasets.reader import RadarClipDataset
from rfworld.datasets.sequence import encode_power, read_power
from rfworld.errors import InputError
from rfworld.learning import resident
from rfworld.learning.loading import EpochSampler, RunBatches
from rfworld.learning.resident import ResidentMaps
from rfworld.learning.train import TrainConfig


@pytest.fixture(scope="module")
def half_corpus(tiny_corpus, tmp_path_factory):
    """The tiny corpus with its heatmaps rewritten as float16 dB (the storage of large corpora)."""
    out = tmp_path_factory.mktemp("half") / "tiny16"
    shutil.copytree(tiny_corpus, out)
    for path in (out / "sequences").glob("*.h5"):
        with h5py.File(path, "r+") as f:
            for view in ("horizontal", "vertical"):
                power = read_power(f["radar"][view])
                del f["radar"][view]
                f["radar"].create_dataset(view, data=encode_power(power, "float16"))
                f["radar"][view].attrs["storage"] = "float16"
    return out


@pytest.mark.parametrize("storage", ["float32", "float16"])
def test_resident_batches_are_the_readers_bit_for_bit(storage, tiny_corpus, half_corpus):
    """Jittered batches of clips over every sequence: the maps cut from device memory equal
    those the reader returns with the labels, bit for bit, and the labels are untouched."""
    corpus = tiny_corpus if storage == "float32" else half_corpus
    ds = RadarClipDataset(corpus, "train", clip_len=20, stride=10)
    assert len({c.sequence_id for c in ds.clips}) > 1
    held = ResidentMaps(ds, torch.device("cpu"), workers=1)
    assert held.storage == {"horizontal": storage, "vertical": storage}
    light = ds.without_heatmaps()
    batches = RunBatches(EpochSampler(len(ds), seed=3), 3, 0, 2, jitter=7, seed=3)
    for indices in batches:
        want = default_collate([ds[i] for i in indices])
        got = held.fill(default_collate([light[i] for i in indices]))
        assert set(got) == set(want)
        for key, value in want.items():
            assert got[key].dtype == value.dtype, key
            assert torch.equal(got[key].view(-1), value.view(-1)), key
            assert got[key].shape == value.shape, key


def test_training_on_resident_maps_is_training_on_the_files(half_corpus, tmp_path):
    """A pose run on held maps gives the files run's losses exactly, with mirroring and jitter
    on, and either store resumes the other's run (a speed setting)."""
    import dataclasses

    from rfworld.learning.tasks.pose import train_pose
    from rfworld.learning.train import _refuse_other_settings

    base = dict(batch_size=4, clip_len=20, stride=10, width=4, augment="mirror", clip_jitter=5)
    base |= dict(box_gate_m=0.0, epochs=1)
    tune = dict(setting="finetune", progress=False)
    files = train_pose(half_corpus, tmp_path / "files", TrainConfig(**base), **tune)
    held = TrainConfig(heatmap_store="device", **base)
    device = train_pose(half_corpus, tmp_path / "device", held, **tune)
    assert [e["loss"] for e in device["epochs"]] == [e["loss"] for e in files["epochs"]]
    assert device["heatmaps_held_gib"] > 0 and "heatmaps_held_gib" not in files
    state = {"config": dataclasses.asdict(TrainConfig(**base)), "name": "pose"}
    _refuse_other_settings(state, held, "pose", "pose", tmp_path / "files")  # no error


def test_maps_too_large_for_the_device_are_refused_naming_the_setting(tiny_corpus, monkeypatch):
    ds = RadarClipDataset(tiny_corpus, "train", clip_len=20)
    monkeypatch.setattr(resident, "_available_bytes", lambda device: 1000)
    with pytest.raises(InputError, match="heatmap_store device: the split's maps need"):
        ResidentMaps(ds, torch.device("cpu"))
    with pytest.raises(InputError, match="heatmap_store: unknown 'ram'; choose one of: files, dev"):
        TrainConfig(heatmap_store="ram").validated()
