"""A frozen encoder's features, cached per clip, are what the encoder gives for the clip, and
training every task with fixed features follows the same loss curve as encoding every batch."""

import json

import pytest
import torch

import rfworld.learning.tasks as tasks_module
import rfworld.learning.tasks.pose as pose_module
from rfworld.cli import train_main
from rfworld.datasets.reader import RadarClipDataset
from rfworld.learning.features import FeatureCache
from rfworld.learning.model import ModelConfig, RadarEncoder


def _batch(clips):
    return {
        "sequence": torch.tensor([s for s, _ in clips]),
        "start": torch.tensor([t for _, t in clips]),
    }


def test_cached_features_are_the_encoders_for_each_clip():
    torch.manual_seed(0)
    encoder = RadarEncoder(ModelConfig(width=4, encoder_blocks=3)).eval()
    clips = {(0, 0): 0, (0, 5): 1, (1, 0): 2}
    x = {"horizontal": torch.randn(3, 6, 16, 16), "vertical": torch.randn(3, 6, 16, 8)}

    def inputs(keys):
        return {v: t[[clips[k] for k in keys]] for v, t in x.items()}

    cache = FeatureCache()
    for keys in ([(0, 0), (0, 5)], [(0, 5), (1, 0)]):  # each runs the encoder: a clip is new
        cache(encoder, inputs(keys), _batch(keys))
    assert (cache.misses, cache.hits, len(cache)) == (2, 0, 3)
    keys = [(1, 0), (0, 0), (0, 5)]
    got = cache(encoder, inputs(keys), _batch(keys))
    assert cache.hits == 1
    with torch.no_grad():
        want = encoder(inputs(keys))
    for v in want:
        torch.testing.assert_close(got[v], want[v], rtol=1e-5, atol=1e-6)
    # A batch with clips both new and kept encodes only the new ones and matches the encoder.
    clips[(2, 0)] = 3
    x = {v: torch.cat([t, torch.randn(1, *t.shape[1:])]) for v, t in x.items()}
    keys = [(0, 5), (2, 0), (1, 0)]
    got = cache(encoder, inputs(keys), _batch(keys))
    assert (cache.misses, cache.clips_encoded, len(cache)) == (3, 4, 4)
    with torch.no_grad():
        want = encoder(inputs(keys))
    for v in want:
        torch.testing.assert_close(got[v], want[v], rtol=1e-5, atol=1e-6)
    assert cache.stats()["clips"] == 4 and cache.stats()["bytes"] == cache.bytes > 0
    # Nothing kept beyond its budget: every batch then runs the encoder.
    none = FeatureCache(max_bytes=0)
    for _ in range(2):
        none(encoder, inputs(keys), _batch(keys))
    assert (none.misses, none.hits, len(none), none.bytes) == (2, 0, 0, 0)
    with pytest.raises(ValueError, match="max_bytes"):
        FeatureCache(max_bytes=-1)


@pytest.mark.parametrize("task", ["pose", "action"])
def test_fixed_feature_training_is_the_same_with_the_cache(
    task, tiny_corpus, tmp_path, monkeypatch
):
    """Once the cache holds every training clip, the later epochs read no heatmaps. (Pose also
    caches its validation split's features in a second cache, and once it holds every clip its
    validations read no heatmaps: the same errors from fewer reads.)"""
    module = pose_module if task == "pose" else tasks_module
    reads = []
    getitem = RadarClipDataset.__getitem__

    def counted(self, k):  # heatmap reads
        reads[-1] += self.heatmaps
        return getitem(self, k)

    monkeypatch.setattr(RadarClipDataset, "__getitem__", counted)

    def run(name, max_bytes):
        made = []
        reads.append(0)

        def cache():
            made.append(FeatureCache(max_bytes))
            return made[-1]

        monkeypatch.setattr(module, "FeatureCache", cache)
        args = ["--task", task, "--data", str(tiny_corpus), "--out", str(tmp_path / name),
                "--epochs", "3", "--batch-size", "2", "--clip-len", "40", "--stride", "10",
                "--width", "4", "--no-progress"]  # fmt: skip
        assert train_main(args) == 0
        lines = (tmp_path / name / "log.jsonl").read_text().splitlines()
        metrics = json.loads((tmp_path / name / "metrics.json").read_text())
        # The metrics report the train cache's counters and each epoch's seconds.
        assert metrics["run_stats"]["feature_cache"] == made[0].stats()
        assert [e["epoch"] for e in metrics["epoch_seconds"]] == [1, 2, 3]
        assert all(e["train_s"] > 0 for e in metrics["epoch_seconds"])
        vals = [e.get("val_error") for e in metrics["epochs"]]
        return [json.loads(line)["loss"] for line in lines], made, vals

    (cached, kept, val_kept), (uncached, none, val_none) = (
        run("cached", 1 << 30),
        run("uncached", 0),
    )
    # Epochs 2 and 3 read no training heatmaps, and for pose validations 2 and 3 none either.
    saved = 2 * len(RadarClipDataset(tiny_corpus, "train", 40, 10))
    if task == "pose":  # the same validation errors
        assert len(val_kept) == 3 and val_kept == pytest.approx(val_none, rel=1e-4)
        saved += 2 * len(RadarClipDataset(tiny_corpus, "val", 40, 10))
    assert reads[1] - reads[0] == saved
    assert len(kept) == len(none) == (2 if task == "pose" else 1)
    assert all(c.hits > 0 for c in kept)  # epochs 2 and 3 gathered from the caches
    assert all(c.hits == 0 and len(c) == 0 for c in none)
    assert len(cached) == len(uncached) >= 3
    assert cached == pytest.approx(uncached, rel=1e-4)
