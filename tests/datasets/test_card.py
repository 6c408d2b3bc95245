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
