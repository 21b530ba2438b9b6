"""Export a preference dataset's labels in the formats of Uni-RLHF and of Preference Transformer.

For a dataset id such as ``risky/gridworld-layout1-v0`` (``NAME`` is the id with ``/`` replaced by ``-``:
``risky-gridworld-layout1-v0``, which plays the part of the D4RL env name in both clients), ``Q`` queries of
length ``L`` and ``TAG`` the first 32 hex digits of the table's sha256 (where Uni-RLHF puts a random uuid):

``format="uni-rlhf"`` (read by Clean-Offline-RLHF's ``rlhf/train_reward_model.py``: the files of
``DIR/{env}_human_labels`` whose names contain ``domain_{domain}_env_{env}_num_{Q}_len_{L}``, sorted, are
labels, indices 1, indices 2; here ``domain`` is ``risky`` and ``env`` is ``NAME``)::

    NAME_human_labels/human_label_domain_risky_env_NAME_num_Q_len_L_TAG.pkl   labels, (Q,) int64
    NAME_human_labels/indices_1_domain_risky_env_NAME_num_Q_len_L_TAG.pkl     segment 1 starts, (Q,) int64
    NAME_human_labels/indices_2_domain_risky_env_NAME_num_Q_len_L_TAG.pkl     segment 2 starts, (Q,) int64

``format="preference-transformer"`` (read by Preference Transformer's ``JaxPref/new_preference_reward_main.py``:
the three files of ``DIR/{env}``, sorted, are indices 2, indices 1, labels)::

    NAME/indices_2_numQ    NAME/indices_numQ    NAME/label_human

and for both, next to the folder, ``NAME_transitions.npz``: the flat transition arrays.

Each label file holds one pickled numpy array, written so that any numpy >= 1.21 reads it (see
:func:`numpy1_pickle`; Uni-RLHF pins numpy 1.23). Labels follow Uni-RLHF: ``0`` segment 1 preferred (our label
> 0.5), ``1`` segment 2 preferred (< 0.5), ``-1`` equally preferred (exactly 0.5). Indices are flat transition
indices (contract 4) into the arrays of ``NAME_transitions.npz``: ``observations`` (N, obs_dim, flattened like
``gymnasium.spaces.flatten``), ``actions`` (N, act_dim), ``next_observations`` (N, obs_dim), ``rewards``,
``costs``, ``terminals``, ``timeouts`` (N,) - D4RL's ``qlearning_dataset`` layout, which both clients read with
``observations[start:start + L]``. A query whose segment does not fit inside its episode (an episode shorter
than ``L``) would read across an episode boundary there, so it is left out; the count is returned. The label
folder is replaced as a whole (both clients fail on a stray file in it).
"""

from __future__ import annotations

import copyreg
import hashlib
import io
import os
import pickle
import shutil
import tempfile
from pathlib import Path

import numpy as np

from risky_envs._atomic import atomic_path
from risky_envs.datasets.flatten import flatten_steps
from risky_envs.datasets.reader import LabelledDataset, load_preference_dataset

FORMATS = ("uni-rlhf", "preference-transformer")


def uni_rlhf_labels(label: np.ndarray) -> np.ndarray:
    """Our probabilities -> Uni-RLHF's 0 (first preferred) / 1 (second) / -1 (equal)."""
    return np.where(label > 0.5, 0, np.where(label < 0.5, 1, -1)).astype(np.int64)


def _reduce_plain(array: np.ndarray):
    if array.dtype.kind not in "biuf":
        raise ValueError(f"numpy1_pickle: only bool and number arrays, got dtype {array.dtype}")
    if array.size == 0:
        return np.zeros, (array.shape, array.dtype.str)
    return np.array, (array.tolist(), array.dtype.str)


def numpy1_pickle(obj) -> bytes:
    """Pickle ``obj`` (arrays, or containers of them) so that numpy 1.21 and later unpickle the same arrays.

    numpy 2 pickles an array through ``numpy._core.multiarray._reconstruct``, which numpy < 1.26 lacks
    (``ModuleNotFoundError: No module named 'numpy._core'``). Here an array is pickled as the call
    ``numpy.array(nested_list, dtype_string)`` (``numpy.zeros(shape, dtype_string)`` when empty): plain Python
    numbers, exact for bool, integer and float dtypes, and the only names in the stream are ``numpy.array``
    and ``numpy.zeros``. Protocol 4, as the clients' own files.
    """
    buffer = io.BytesIO()
    pickler = pickle.Pickler(buffer, protocol=4)
    pickler.dispatch_table = {**copyreg.dispatch_table, np.ndarray: _reduce_plain}
    pickler.dump(obj)
    return buffer.getvalue()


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


def _queries(dataset_id: str, data: LabelledDataset) -> tuple[int, dict[str, np.ndarray], int]:
    """Segment length, the exported labels and flat starts, and how many queries were left out."""
    t = data.table
    lengths = set(t.length.tolist())
    if len(lengths) > 1:
        raise ValueError(f"{dataset_id}: the export needs one segment length, the table has {sorted(lengths)}")
    length = lengths.pop() if lengths else 0
    ep_len = data.episode_lengths
    fits = (t.start_1 + t.length <= ep_len[t.episode_1]) & (t.start_2 + t.length <= ep_len[t.episode_2])
    arrays = {
        "labels": uni_rlhf_labels(t.label[fits]),
        "indices_1": data.flat_index(t.episode_1[fits], t.start_1[fits]).astype(np.int64),
        "indices_2": data.flat_index(t.episode_2[fits], t.start_2[fits]).astype(np.int64),
    }
    return length, arrays, int((~fits).sum())


def export(dataset_id: str, out_dir: str | os.PathLike, format: str = "uni-rlhf", verify: bool = False) -> dict:
    """Write the label files of ``format`` (see the module docstring) and the transitions under ``out_dir``;
    ``verify`` hashes every installed file again first (see :func:`~risky_envs.datasets.reader.installed_folder`).

    Returns ``{"folder", "queries", "dropped", "files"}``.
    """
    if format not in FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {format!r}")
    data = load_preference_dataset(dataset_id, verify=verify)
    length, arrays, dropped = _queries(dataset_id, data)
    name, q = dataset_id.replace("/", "-"), int(arrays["labels"].size)
    if format == "uni-rlhf":
        digest = hashlib.sha256((data.dataset.storage.data_path / "preferences.csv").read_bytes()).hexdigest()
        suffix = f"domain_risky_env_{name}_num_{q}_len_{length}_{digest[:32]}.pkl"
        folder_name = f"{name}_human_labels"
        files = {
            f"human_label_{suffix}": "labels",
            f"indices_1_{suffix}": "indices_1",
            f"indices_2_{suffix}": "indices_2",
        }
    else:
        folder_name = name
        files = {f"indices_2_num{q}": "indices_2", f"indices_num{q}": "indices_1", "label_human": "labels"}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    folder = _write_folder(out / folder_name, {file: numpy1_pickle(arrays[key]) for file, key in files.items()})
    npz = out / f"{name}_transitions.npz"
    with atomic_path(npz) as tmp, open(tmp, "xb") as f:
        np.savez(f, **transitions(data))
    paths = [str(folder / n) for n in files] + [str(npz)]
    return {"folder": str(folder), "queries": q, "dropped": dropped, "files": paths}


def export_uni_rlhf(dataset_id: str, out_dir: str | os.PathLike) -> dict:
    """``export(dataset_id, out_dir, "uni-rlhf")``."""
    return export(dataset_id, out_dir, "uni-rlhf")


def export_preference_transformer(dataset_id: str, out_dir: str | os.PathLike) -> dict:
    """``export(dataset_id, out_dir, "preference-transformer")``."""
    return export(dataset_id, out_dir, "preference-transformer")


def _write_folder(folder: Path, files: dict[str, bytes]) -> Path:
    """Replace ``folder`` by one holding exactly ``files``: staged beside it, then swapped in by renames."""
    stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(stage, 0o777 & ~umask)  # mkdtemp's 0o700 would make the exported folder private
    try:
        for file_name, payload in files.items():
            (stage / file_name).write_bytes(payload)
        if folder.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{folder.name}.old.", dir=folder.parent))
            os.rename(folder, old / folder.name)
            os.rename(stage, folder)
            shutil.rmtree(old)
        else:
            os.rename(stage, folder)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return folder
