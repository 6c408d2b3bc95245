"""Shared fixtures: one tiny corpus generated once per test session."""

from __future__ import annotations

import pytest

from rfworld.pipeline import CorpusConfig, generate_corpus

TINY = CorpusConfig(
    rooms=2,
    subjects=3,
    duration_s=1.5,
    rays_azimuth=48,
    rays_elevation=32,
    body_rays_azimuth=16,
    body_rays_elevation=16,
    max_people=1,
)
"""A corpus small enough for every test: 3 sequences of 45 frames (with rays over the people)."""


@pytest.fixture(scope="session")
def tiny_corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus") / "tiny"
    generate_corpus(out, TINY, progress=False)
    return out
