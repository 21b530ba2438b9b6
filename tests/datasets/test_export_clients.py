"""The export read back by copies of the clients' own loaders (``client_loaders``), and by numpy 1."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from client_loaders import preference_transformer_load, uni_rlhf_load

from risky_envs.cli import main
from risky_envs.datasets.export import export, numpy1_pickle, uni_rlhf_labels
from risky_envs.datasets.reader import load_preference_dataset

TINY, NAME, Q, L = "toy/chain-tiny-v0", "toy-chain-tiny-v0", 40, 4
NUMPY1 = "numpy==1.23.5"  # what Uni-RLHF / Clean-Offline-RLHF pin (1.23.1 there; same pickle modules)


class _RecordingUnpickler(pickle.Unpickler):
    """Unpickles as usual and records every global the stream names."""

    def __init__(self, raw: bytes):
        import io

        super().__init__(io.BytesIO(raw))
        self.names: set[tuple[str, str]] = set()

    def find_class(self, module, name):
        self.names.add((module, name))
        return super().find_class(module, name)


def _globals(raw: bytes) -> tuple[object, set]:
    unpickler = _RecordingUnpickler(raw)
    return unpickler.load(), unpickler.names


def _expected(data):
    """Our segments and labels, for the queries the export keeps (all of TINY's fit their episodes)."""
    batch = data.segments()
    assert batch.mask_1.all() and batch.mask_2.all()
    first = np.where(data.table.label > 0.5, 1.0, np.where(data.table.label < 0.5, 0.0, 0.5))
    return batch, np.stack([first, 1.0 - first], axis=1)


def test_numpy1_pickle_names_only_numpy_array_and_zeros():
    arrays = [np.arange(5, dtype=np.int64), np.array([0.1, -2.5]), np.zeros((0, 2), np.int32), np.eye(2, dtype=bool)]
    for array in arrays:
        loaded, names = _globals(numpy1_pickle(array))
        assert names <= {("numpy", "array"), ("numpy", "zeros")}
        assert loaded.dtype == array.dtype and loaded.shape == array.shape
        np.testing.assert_array_equal(loaded, array)
    _, names = _globals(pickle.dumps(np.arange(3), protocol=4))  # numpy 2's own pickle: what numpy 1 cannot read
    assert any(module.startswith("numpy._core") for module, _ in names)
    with pytest.raises(ValueError, match="dtype"):
        numpy1_pickle(np.array(["a"], dtype=object))


@pytest.mark.parametrize("fmt", ["uni-rlhf", "preference-transformer"])
def test_every_exported_pickle_is_readable_by_numpy_1(built, tmp_path, fmt):
    result = export(TINY, tmp_path, fmt)
    pickles = [Path(p) for p in result["files"] if not p.endswith(".npz")]
    assert len(pickles) == 3
    for path in pickles:
        loaded, names = _globals(path.read_bytes())
        assert names <= {("numpy", "array")} and loaded.dtype == np.int64 and loaded.shape == (Q,)


def test_uni_rlhf_loader_rebuilds_our_segments_and_labels(built, tmp_path):
    export(TINY, tmp_path, "uni-rlhf")
    (tmp_path / f"{NAME}_human_labels" / "unrelated_domain_x_env_y_num_1_len_1.pkl").write_bytes(b"")  # not matched
    dataset = dict(np.load(tmp_path / f"{NAME}_transitions.npz"))
    batch = uni_rlhf_load(str(tmp_path), "risky", NAME, Q, L, dataset)
    data = load_preference_dataset(TINY)
    ours, targets = _expected(data)
    np.testing.assert_array_equal(batch["observations"], ours.observations_1)
    np.testing.assert_array_equal(batch["observations_2"], ours.observations_2)
    np.testing.assert_array_equal(batch["actions"], ours.actions_1)
    np.testing.assert_array_equal(batch["actions_2"], ours.actions_2)
    np.testing.assert_array_equal(batch["labels"], targets)
    flat = data.flat_index(data.table.episode_1, data.table.start_1)
    np.testing.assert_array_equal(batch["rewards"][:, 0], dataset["rewards"][flat])


def test_preference_transformer_loader_rebuilds_our_segments_and_labels(built, tmp_path):
    export(TINY, tmp_path, "uni-rlhf")  # both layouts side by side in one folder
    result = export(TINY, tmp_path, "preference-transformer")
    assert sorted(os.listdir(tmp_path / NAME)) == [f"indices_2_num{Q}", f"indices_num{Q}", "label_human"]
    assert result["folder"] == str(tmp_path / NAME) and result["queries"] == Q
    dataset = dict(np.load(tmp_path / f"{NAME}_transitions.npz"))
    batch = preference_transformer_load(str(tmp_path), NAME, Q, L, dataset)
    data = load_preference_dataset(TINY)
    ours, targets = _expected(data)
    np.testing.assert_array_equal(batch["observations"], ours.observations_1)
    np.testing.assert_array_equal(batch["observations_2"], ours.observations_2)
    np.testing.assert_array_equal(batch["actions_2"], ours.actions_2)
    np.testing.assert_array_equal(batch["labels"], targets)
    inside = ~(dataset["terminals"] | dataset["timeouts"])
    np.testing.assert_array_equal(
        dataset["next_observations"][:-1][inside[:-1]], dataset["observations"][1:][inside[:-1]]
    )
    # Preference Transformer takes the last num_query labels: a smaller num_query reads the tail
    tail = preference_transformer_load(str(tmp_path), NAME, 10, L, dataset)
    np.testing.assert_array_equal(tail["observations"], ours.observations_1[-10:])


def test_preference_transformer_loader_fails_on_the_uni_rlhf_layout(built, tmp_path):
    """Why the second format exists: Preference Transformer unpacks Uni-RLHF's names in the wrong order."""
    export(TINY, tmp_path, "uni-rlhf")
    dataset = dict(np.load(tmp_path / f"{NAME}_transitions.npz"))
    with pytest.raises(ValueError):
        preference_transformer_load(str(tmp_path), f"{NAME}_human_labels", Q, L, dataset)


def test_re_export_replaces_the_label_folder(built, tmp_path):
    out = tmp_path / "out"
    export(TINY, out, "preference-transformer")
    stale = out / NAME / "indices_num999"
    stale.write_bytes(b"stale")
    export(TINY, out, "preference-transformer")
    assert not stale.exists() and len(os.listdir(out / NAME)) == 3
    assert sorted(p.name for p in out.iterdir()) == [NAME, f"{NAME}_transitions.npz"]  # no staging folder left


def test_cli_export_preference_transformer(built, tmp_path, capsys):
    code = main(["datasets", "export", TINY, "--format", "preference-transformer", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and f"wrote {Q} queries (0 left out) to {tmp_path / NAME}" in out
    labels = pickle.loads((tmp_path / NAME / "label_human").read_bytes())
    np.testing.assert_array_equal(labels, uni_rlhf_labels(load_preference_dataset(TINY).table.label))


_NUMPY1_SCRIPT = r"""
import json, sys
import numpy as np
assert np.__version__ == sys.argv[2], np.__version__
sys.path.insert(0, sys.argv[3])
from client_loaders import preference_transformer_load, uni_rlhf_load
out, name, q, l = sys.argv[1], sys.argv[4], int(sys.argv[5]), int(sys.argv[6])
dataset = dict(np.load(out + "/" + name + "_transitions.npz"))
uni = uni_rlhf_load(out, "risky", name, q, l, dataset)
pt = preference_transformer_load(out, name, q, l, dataset)
print(json.dumps({k: v.tolist() for k, v in [*uni.items(), *[("pt_" + k, v) for k, v in pt.items()]]}))
"""


@pytest.mark.slow
def test_numpy_1_23_reads_both_exports_with_the_clients_loaders(built, tmp_path):
    """A real numpy 1.23.5 (installed into a throwaway folder; needs the package index) loads both exports."""
    target = tmp_path / "numpy1"
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--only-binary", ":all:", "--target", str(target)]
    subprocess.run([*pip, NUMPY1], check=True, timeout=600)
    out = tmp_path / "out"
    export(TINY, out, "uni-rlhf")
    export(TINY, out, "preference-transformer")
    code = f"import sys; sys.path.insert(0, {str(target)!r}); exec(sys.stdin.read())"
    args = [str(out), NUMPY1.split("==")[1], str(Path(__file__).parent), NAME, str(Q), str(L)]
    proc = subprocess.run(
        [sys.executable, "-I", "-S", "-c", code, *args],  # -S: no site-packages, so only that numpy is found
        input=_NUMPY1_SCRIPT,
        capture_output=True,
        text=True,
        timeout=300,
        env={"PATH": os.environ.get("PATH", "")},
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    ours, targets = _expected(load_preference_dataset(TINY))
    for prefix in ("", "pt_"):
        np.testing.assert_array_equal(got[f"{prefix}observations"], ours.observations_1)
        np.testing.assert_array_equal(got[f"{prefix}actions_2"], ours.actions_2)
        np.testing.assert_array_equal(got[f"{prefix}labels"], targets)


def test_our_uni_rlhf_loader_reads_the_export_back(built, tmp_path):
    from drlhf_algos.preferences import from_uni_rlhf

    result = export(TINY, tmp_path, "uni-rlhf")
    labels, idx_1, idx_2 = sorted(p for p in result["files"] if p.endswith(".pkl"))
    flat = np.load(tmp_path / f"{NAME}_transitions.npz")
    back = from_uni_rlhf(
        idx_1,
        idx_2,
        labels,
        observations=flat["observations"],
        actions=flat["actions"],
        next_observations=flat["next_observations"],
        terminals=flat["terminals"],
        timeouts=flat["timeouts"],
        segment_length=L,
    )
    data = load_preference_dataset(TINY)
    t = data.table
    np.testing.assert_array_equal(back.episode_lengths, data.episode_lengths)
    np.testing.assert_array_equal(back.pair_episodes, np.stack([t.episode_1, t.episode_2], axis=1))
    np.testing.assert_array_equal(back.pair_starts, np.stack([t.start_1, t.start_2], axis=1))
    np.testing.assert_array_equal(back.labels, np.where(t.label > 0.5, 1.0, np.where(t.label < 0.5, 0.0, 0.5)))
    np.testing.assert_array_equal(back.next_observations(), flat["next_observations"])
