"""Export a preference dataset in the Uni-RLHF / Preference Transformer label format.

Files written under ``out_dir`` for a dataset id such as ``risky/gridworld-layout1-v0`` (``NAME`` is the id with
``/`` replaced by ``-``: ``risky-gridworld-layout1-v0``; ``Q`` queries of length ``L``; ``TAG`` the first 32 hex
digits of the table's sha256, where Uni-RLHF puts a random uuid)::

    NAME_human_labels/human_label_domain_risky_env_NAME_num_Q_len_L_TAG.pkl   labels, (Q,) int64
    NAME_human_labels/indices_1_domain_risky_env_NAME_num_Q_len_L_TAG.pkl     segment 1 starts, (Q,) int64
    NAME_human_labels/indices_2_domain_risky_env_NAME_num_Q_len_L_TAG.pkl     segment 2 starts, (Q,) int64
    NAME_transitions.npz                                                      the flat transition arrays

Each ``.pkl`` holds one pickled numpy array. Labels follow Uni-RLHF: ``0`` segment 1 preferred (our label
> 0.5), ``1`` segment 2 preferred (< 0.5), ``-1`` equally preferred (exactly 0.5). Indices are flat transition
indices (contract 4) into the arrays of ``NAME_transitions.npz``: ``observations`` (N, obs_dim, flattened like
``gymnasium.spaces.flatten``), ``actions`` (N, act_dim), ``next_observations`` (N, obs_dim), ``rewards``,
``costs``, ``terminals``, ``timeouts`` (N,) - D4RL's ``qlearning_dataset`` layout, which Uni-RLHF reads with
``observations[start:start + L]``. A query whose segment does not fit inside its episode (an episode shorter
than ``L``) would read across an episode boundary there, so it is left out; the count is returned.
"""

from __future__ import annotations

import hashlib
import os
import pickle
from pathlib import Path

import numpy as np

from risky_envs._atomic import atomic_path
from risky_envs.datasets.flatten import flatten_steps
from risky_envs.datasets.reader import LabelledDataset, load_preference_dataset


def uni_rlhf_labels(label: np.ndarray) -> np.ndarray:
    """Our probabilities -> Uni-RLHF's 0 (first preferred) / 1 (second) / -1 (equal)."""
    return np.where(label > 0.5, 0, np.where(label < 0.5, 1, -1)).astype(np.int64)


def transitions(data: LabelledDataset) -> dict[str, np.ndarray]:
    """The flat D4RL-style transition arrays of every episode, in contract 4 order."""
    obs_space, act_space = data.dataset.observation_space, data.dataset.action_space
    parts: dict[str, list] = {k: [] for k in ("observations", "next_observations", "actions", "rewards", "costs")}
    parts.update(terminals=[], timeouts=[])
    for ep in data.episodes:
        flat = flatten_steps(obs_space, ep.observations)
        parts["observations"].append(flat[:-1])
        parts["next_observations"].append(flat[1:])
        parts["actions"].append(flatten_steps(act_space, ep.actions))
        parts["rewards"].append(np.asarray(ep.rewards, dtype=np.float64))
        parts["costs"].append(np.asarray(ep.infos["cost"][1:], dtype=np.float64))
        parts["terminals"].append(np.asarray(ep.terminations, dtype=bool))
        parts["timeouts"].append(np.asarray(ep.truncations, dtype=bool))
    return {k: np.concatenate(v) for k, v in parts.items()}


def export_uni_rlhf(dataset_id: str, out_dir: str | os.PathLike) -> dict:
    """Write the files above; return ``{"folder", "queries", "dropped", "files"}``."""
    data = load_preference_dataset(dataset_id)
    t = data.table
    lengths = set(t.length.tolist())
    if len(lengths) > 1:
        raise ValueError(f"{dataset_id}: Uni-RLHF needs one segment length, the table has {sorted(lengths)}")
    length = lengths.pop() if lengths else 0
    ep_len = data.episode_lengths
    fits = (t.start_1 + t.length <= ep_len[t.episode_1]) & (t.start_2 + t.length <= ep_len[t.episode_2])
    name = dataset_id.replace("/", "-")
    digest = hashlib.sha256((data.dataset.storage.data_path / "preferences.csv").read_bytes()).hexdigest()
    suffix = f"domain_risky_env_{name}_num_{int(fits.sum())}_len_{length}_{digest[:32]}.pkl"
    folder = Path(out_dir) / f"{name}_human_labels"
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {
        f"human_label_{suffix}": uni_rlhf_labels(t.label[fits]),
        f"indices_1_{suffix}": data.flat_index(t.episode_1[fits], t.start_1[fits]).astype(np.int64),
        f"indices_2_{suffix}": data.flat_index(t.episode_2[fits], t.start_2[fits]).astype(np.int64),
    }
    for file_name, array in arrays.items():
        _atomic_write(folder / file_name, pickle.dumps(array, protocol=4))
    npz = Path(out_dir) / f"{name}_transitions.npz"
    with atomic_path(npz) as tmp, open(tmp, "xb") as f:
        np.savez(f, **transitions(data))
    files = [str(folder / n) for n in arrays] + [str(npz)]
    return {"folder": str(folder), "queries": int(fits.sum()), "dropped": int((~fits).sum()), "files": files}


def _atomic_write(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
