"""Offline preference data: transitions with episode boundaries, labelled segment pairs, loaders and batches."""

from drlhf_algos.preferences.batching import (
    PairSampler,
    SegmentBatch,
    SegmentPairBatch,
    gather_segments,
    gather_windows,
    identical_segment_classes,
)
from drlhf_algos.preferences.data import PreferenceData, PreferenceDataError, PrivilegedSignals, SegmentIndex
from drlhf_algos.preferences.integrity import DatasetIntegrityError, dataset_digest
from drlhf_algos.preferences.minari_io import PREFERENCE_COLUMNS, PREFERENCE_SCHEMA_VERSION, from_minari
from drlhf_algos.preferences.npz_io import from_npz, save_npz
from drlhf_algos.preferences.uni_rlhf import from_uni_rlhf

__all__ = [
    "PREFERENCE_COLUMNS",
    "PREFERENCE_SCHEMA_VERSION",
    "DatasetIntegrityError",
    "PairSampler",
    "PreferenceData",
    "PreferenceDataError",
    "PrivilegedSignals",
    "SegmentBatch",
    "SegmentIndex",
    "SegmentPairBatch",
    "dataset_digest",
    "from_minari",
    "from_npz",
    "from_uni_rlhf",
    "gather_segments",
    "gather_windows",
    "identical_segment_classes",
    "save_npz",
]
