"""Combine preference datasets: Minari's ``combine_datasets`` plus the merged preference table.

``minari.combine_datasets`` copies the episodes into a new dataset but not ``data/preferences.csv`` nor its
metadata, so the result carries no preferences. :func:`combine_datasets` runs it and then writes the merged
table, atomically (staged, then installed by one rename, as builds are):

- episode ``e`` of the ``k``-th dataset becomes ``e + (episodes of datasets 0 .. k-1)`` (Minari's numbering);
- annotators with identical descriptions share one id; the others get new ids in order of first appearance;
- every table must have one and the same segment length;
- episode metadata (``policy``), ``behaviour_policies`` (episode ranges shifted) and ``preference_skipped``
  (summed) are carried over, so ``risky-envs datasets info`` reports per policy.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from risky_envs.datasets import install, table
from risky_envs.datasets.reader import LabelledDataset, load_preference_dataset


def _merged_table(parts: Sequence[LabelledDataset]) -> tuple[table.PreferenceTable, list]:
    annotators: list = []
    columns: list[list[np.ndarray]] = [[] for _ in table.HEADER]
    offset = 0
    for part in parts:
        ids = []
        for spec in part.annotators:
            if spec not in annotators:
                annotators.append(spec)
            ids.append(annotators.index(spec))
        t = part.table
        shifted = (t.episode_1 + offset, t.start_1, t.episode_2 + offset, t.start_2, t.length, t.label)
        for column, values in zip(columns, (*shifted, np.asarray(ids, dtype=np.int64)[t.annotator]), strict=True):
            column.append(values)
        offset += int(part.dataset.total_episodes)
    return table.PreferenceTable(*(np.concatenate(c) for c in columns)), annotators


def _merged_policies(parts: Sequence[LabelledDataset]) -> list[dict]:
    policies, offset = [], 0
    for part in parts:
        for p in json.loads(part.dataset.storage.metadata.get("behaviour_policies", "[]")):
            policies.append({**p, "episodes": [p["episodes"][0] + offset, p["episodes"][1] + offset]})
        offset += int(part.dataset.total_episodes)
    return policies


def combine_datasets(dataset_ids: Sequence[str], new_dataset_id: str) -> Path:
    """Combine installed preference datasets into ``new_dataset_id``, tables included; return its folder."""
    import minari

    install.check_dataset_id(new_dataset_id)
    if len(dataset_ids) < 2:
        raise ValueError(f"dataset_ids: combine needs at least two datasets, got {list(dataset_ids)}")
    parts = [load_preference_dataset(i) for i in dataset_ids]  # each table checked against its sha256
    lengths = sorted({int(n) for p in parts for n in set(p.table.length.tolist())})
    if len(lengths) > 1:
        raise ValueError(f"dataset_ids: the tables' segment lengths differ ({lengths}); a table has one length")
    root = install.datasets_root()
    with install.id_lock(new_dataset_id, root):
        if install.is_installed(new_dataset_id, root):
            raise FileExistsError(
                f"dataset {new_dataset_id} is already installed at {install.dataset_dir(new_dataset_id)}"
            )
        with install.staging_dir(new_dataset_id, root) as stage:
            (stage / new_dataset_id).parent.mkdir(parents=True, exist_ok=True)
            with install.minari_root(stage), warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                combined = minari.combine_datasets([p.dataset for p in parts], new_dataset_id)
            storage = combined.storage
            episode_metadata = [
                m for p in parts for m in p.dataset.storage.get_episode_metadata(p.dataset.episode_indices)
            ]
            own = {"id", "seed", "total_steps"}  # written by Minari's combine itself
            storage.update_episode_metadata([{k: v for k, v in m.items() if k not in own} for m in episode_metadata])
            merged, annotators = _merged_table(parts)
            first = parts[0].dataset.storage.metadata
            storage.update_metadata(
                {
                    "preference_schema_version": table.SCHEMA_VERSION,
                    "preference_file": table.FILE_NAME,
                    "preference_sha256": table.write_csv(storage.data_path / table.FILE_NAME, merged),
                    "preference_annotators": json.dumps(annotators),
                    "preference_skipped": sum(
                        int(p.dataset.storage.metadata.get("preference_skipped", 0)) for p in parts
                    ),
                    "behaviour_policies": json.dumps(_merged_policies(parts)),
                    **{k: first[k] for k in ("env_id", "env_kwargs") if k in first},
                }
            )
            return install.install_staged(stage / new_dataset_id, new_dataset_id, root)
