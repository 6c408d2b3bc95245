"""Corpus format, writer, reader, splits, validation and previews.

``rfworld.datasets.reader`` needs torch; the other modules need only numpy, h5py and mcap.
"""

from rfworld.datasets.schema import (
    KEYPOINT_NAMES,
    SCHEMA_VERSION,
    SKELETON_EDGES,
    GridSpec,
    read_manifest,
    read_split,
)
from rfworld.datasets.sequence import SequenceData, write_sequence
from rfworld.datasets.splits import labeled_split_name, make_splits
from rfworld.datasets.validate import ValidationReport, validate_corpus
from rfworld.datasets.writer import CorpusWriter, check_output_dir

__all__ = [
    "KEYPOINT_NAMES",
    "SCHEMA_VERSION",
    "SKELETON_EDGES",
    "CorpusWriter",
    "GridSpec",
    "SequenceData",
    "ValidationReport",
    "check_output_dir",
    "read_manifest",
    "read_split",
    "labeled_split_name",
    "make_splits",
    "validate_corpus",
    "write_sequence",
]
