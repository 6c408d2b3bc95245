"""The dataset card: counts read back from the corpus's own labels."""

import h5py
import numpy as np

from rfworld.datasets.card import corpus_stats, write_card
from rfworld.datasets.schema import read_manifest


def test_card_reports_the_vital_signs_of_present_people(tiny_corpus, tmp_path):
    manifest = read_manifest(tiny_corpus)
    stats = corpus_stats(tiny_corpus, manifest)
    rates = []
    for e in manifest["sequences"]:
        with h5py.File(tiny_corpus / e["file"]) as f:
            rates.append(f["labels/breathing_rate_bpm"][()][f["labels/present"][()]])
    rates = np.concatenate(rates)
    lo, mean, hi = stats.vitals["breathing_rate_bpm"]
    assert (lo, hi) == (rates.min(), rates.max())
    assert abs(mean - rates.mean()) < 1e-4
    assert sum(stats.breathing_events.values()) == len(rates)
    text = write_card(tiny_corpus, manifest).read_text()
    assert "## Vital signs" in text and "`heart_rate_bpm` [1/min]" in text


def test_card_says_each_identity_s_rooms_and_the_stored_heatmap_format(tiny_corpus, tmp_path):
    import json
    import shutil

    manifest = read_manifest(tiny_corpus)
    rooms = {}
    for e in manifest["sequences"]:
        for s in e["subjects"][:1]:
            rooms.setdefault(s, set()).add(e["room_index"])
    sizes = sorted({len(v) for v in rooms.values()})
    text = write_card(tiny_corpus, manifest).read_text()
    span = f"{sizes[0]}" if len(sizes) == 1 else f"{sizes[0]} to {sizes[-1]}"
    assert f"identities, each in {span} rooms" in text and "float32 power [W]" in text
    half = tmp_path / "half"
    shutil.copytree(tiny_corpus, half)
    manifest["config"]["storage"] = "float16"
    (half / "manifest.json").write_text(json.dumps(manifest))
    assert "float16 10 log10(P / 1 W) [dB]" in write_card(half, manifest).read_text()
