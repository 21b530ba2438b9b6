"""Small faithful copies of how two client projects find and read preference label files.

Only numpy, os and pickle: :mod:`test_export_clients` also runs them under numpy 1.23 in a subprocess.

- :func:`uni_rlhf_load` mirrors pickxiguapi/Clean-Offline-RLHF (the Uni-RLHF offline benchmark, commit 3053501)
  ``rlhf/train_reward_model.py``: the label discovery in ``train()`` and ``load_queries_with_indices()`` on its
  human-label branch (``scripted_teacher=False``).
- :func:`preference_transformer_load` mirrors csmile-1006/PreferenceTransformer (commit f71647b)
  ``JaxPref/new_preference_reward_main.py`` (label discovery) and ``JaxPref/reward_transform.py``
  ``load_queries_with_indices()`` on its human-label branch.

Both then read ``dataset[key][start:start + len_query]`` into zero arrays of ``(num_query, len_query, dim)``
for the last ``num_query`` labels, and turn labels into two-column targets ``[1, 0]`` / ``[0, 1]`` / ``[.5, .5]``.
"""

from __future__ import annotations

import os
import pickle

import numpy as np


def _segments(dataset, num_query, len_query, saved_indices, saved_labels, keys):
    """The shared body of both clients' ``load_queries_with_indices`` (human labels)."""
    out = {key: [np.zeros((num_query, len_query) + dataset[key].shape[1:]) for _ in range(2)] for key in keys}
    query_range = np.arange(len(saved_labels) - num_query, len(saved_labels))
    for query_count, i in enumerate(query_range):
        temp_count = 0
        while temp_count < 2:
            start_idx = saved_indices[temp_count][i]
            end_idx = start_idx + len_query
            for key in keys:
                out[key][temp_count][query_count] = dataset[key][start_idx:end_idx]
            temp_count += 1
    human_labels = np.zeros((len(saved_labels), 2))
    human_labels[np.array(saved_labels) == 0, 0] = 1.0
    human_labels[np.array(saved_labels) == 1, 1] = 1.0
    human_labels[np.array(saved_labels) == -1] = 0.5
    batch = {"labels": human_labels[query_range]}
    for key in keys:
        batch[key], batch[f"{key}_2"] = out[key]
    return batch


def uni_rlhf_load(data_dir, domain, env, num_query, len_query, dataset):
    """Clean-Offline-RLHF: files of ``{data_dir}/{env}_human_labels`` matching the suffix, sorted and unpacked."""
    data_dir = os.path.join(data_dir, f"{env}_human_labels")
    if not os.path.exists(data_dir):
        raise ValueError("Label not found")
    suffix = f"domain_{domain}_env_{env}_num_{num_query}_len_{len_query}"
    matched_file = []
    for file_name in os.listdir(data_dir):
        if suffix in file_name:
            matched_file.append(file_name)
    label_file, indices_1_file, indices_2_file = sorted(matched_file)
    with open(os.path.join(data_dir, label_file), "rb") as fp:
        label_file = pickle.load(fp)
    with open(os.path.join(data_dir, indices_1_file), "rb") as fp:
        human_indices_1 = pickle.load(fp)
    with open(os.path.join(data_dir, indices_2_file), "rb") as fp:
        human_indices_2 = pickle.load(fp)
    return _segments(
        dataset,
        num_query,
        len_query,
        [human_indices_1, human_indices_2],
        label_file,
        ("observations", "actions", "rewards"),
    )


def preference_transformer_load(data_dir, env, num_query, query_len, dataset):
    """Preference Transformer: the three files of ``{data_dir}/{env}``, sorted, are indices 2, indices 1, labels."""
    base_path = os.path.join(data_dir, env)
    human_indices_2_file, human_indices_1_file, human_labels_file = sorted(os.listdir(base_path))
    with open(os.path.join(base_path, human_indices_1_file), "rb") as fp:
        human_indices = pickle.load(fp)
    with open(os.path.join(base_path, human_indices_2_file), "rb") as fp:
        human_indices_2 = pickle.load(fp)
    with open(os.path.join(base_path, human_labels_file), "rb") as fp:
        human_labels = pickle.load(fp)
    keys = ("observations", "next_observations", "actions", "rewards")
    return _segments(dataset, num_query, query_len, [human_indices, human_indices_2], human_labels, keys)
