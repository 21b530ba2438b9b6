"""One preference-table contract read by two packages that never import each other: the same fixtures through
``risky_envs``' reader and ``drlhf_algos``' reader give the same fields, and both refuse the same rows; the same for
the flattening of observations and for normalised score and cost."""

from __future__ import annotations

import hashlib
import re

import gymnasium as gym
import numpy as np
import pytest

from drlhf_algos.benchmark.intervals import Reference, dataset_reference
from drlhf_algos.preferences.data import PreferenceDataError
from drlhf_algos.preferences.minari_io import PREFERENCE_COLUMNS, _flatten_observations, read_preference_table
from risky_envs.datasets import table
from risky_envs.datasets.flatten import flatten_steps
from risky_envs.datasets.reference import normalized_cost

HEADER = "episode_1,start_1,episode_2,start_2,length,label,annotator\n"
VALID = {
    "rows": HEADER + "0,0,1,3,8,1.0,0\n2,5,0,0,8,0.5,1\n1,2,2,0,8,0.1,0\n3,0,1,0,8,0.0,2\n",
    "no rows": HEADER,
    "no final newline": HEADER + "0,0,1,3,8,0.7000000000000001,0",
    "spaces around integers": HEADER + " 0,0 ,1,3,8,1.0,0\n",  # int() strips them on both sides
}
MALFORMED = {  # name -> (text, line named in the error; None for the header)
    "empty file": ("", None),
    "spaced header": (HEADER.replace(",", ", "), None),
    "header without annotator": (HEADER.replace(",annotator", ""), None),
    "blank line": (HEADER + "0,0,1,3,8,1.0,0\n\n1,0,2,0,8,0.0,0\n", 3),
    "six fields": (HEADER + "0,0,1,3,8,1.0\n", 2),
    "eight fields": (HEADER + "0,0,1,3,8,1.0,0,0\n", 2),
    "float episode": (HEADER + "0,0,1,3,8,1.0,0\n1.0,0,2,0,8,0.0,0\n", 3),
    "negative episode": (HEADER + "-1,0,1,3,8,1.0,0\n", 2),
    "negative start": (HEADER + "0,-1,1,3,8,1.0,0\n", 2),
    "zero length": (HEADER + "0,0,1,3,0,1.0,0\n", 2),
    "negative annotator": (HEADER + "0,0,1,3,8,1.0,-2\n", 2),
    "label above 1": (HEADER + "0,0,1,3,8,1.5,0\n", 2),
    "label below 0": (HEADER + "0,0,1,3,8,-0.1,0\n", 2),
    "NaN label": (HEADER + "0,0,1,3,8,nan,0\n", 2),
    "infinite label": (HEADER + "0,0,1,3,8,inf,0\n", 2),
    "text label": (HEADER + "0,0,1,3,8,yes,0\n", 2),
    "mixed lengths": (HEADER + "0,0,1,3,8,1.0,0\n1,0,2,0,9,0.0,0\n", None),
}


def _both(tmp_path, text: str):
    """(risky_envs' table, drlhf_algos' columns) of one csv text, or the exception each raised."""
    path = tmp_path / "preferences.csv"
    path.write_bytes(text.encode("utf-8"))
    results = []
    for read in (lambda: table.read_csv(path), lambda: read_preference_table(text, str(path))):
        try:
            results.append(read())
        except ValueError as exc:
            results.append(exc)
    return results


def test_both_packages_name_the_same_columns():
    assert table.HEADER == PREFERENCE_COLUMNS and HEADER == ",".join(PREFERENCE_COLUMNS) + "\n"


@pytest.mark.parametrize("name", sorted(VALID))
def test_both_readers_give_the_same_fields(tmp_path, name):
    ours, theirs = _both(tmp_path, VALID[name])
    assert isinstance(ours, table.PreferenceTable), ours
    for column in PREFERENCE_COLUMNS:
        mine, other = getattr(ours, column), theirs[column]
        assert mine.dtype == other.dtype == (np.float64 if column == "label" else np.int64)
        assert np.array_equal(mine, other), column


def test_the_labels_round_trip_from_the_writer(tmp_path):
    rows = [(0, 0, 1, 3, 8, 0.1 + 0.2, 0), (2, 5, 0, 0, 8, 1 / 3, 1)]
    ours, theirs = _both(tmp_path, table.to_csv_bytes(table.PreferenceTable.from_rows(rows)).decode())
    assert ours.label.tolist() == theirs["label"].tolist() == [0.1 + 0.2, 1 / 3]


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_both_readers_refuse_the_same_rows(tmp_path, name):
    text, line = MALFORMED[name]
    ours, theirs = _both(tmp_path, text)
    assert isinstance(ours, ValueError) and isinstance(theirs, PreferenceDataError), (ours, theirs)
    for exc in (ours, theirs):
        assert "\n" not in str(exc) and "preferences.csv" in str(exc)
        if line is not None:
            assert re.search(rf"(:|line ){line}\b", str(exc)), str(exc)


SPACES = {
    "box": (gym.spaces.Box(-1, 1, (2, 3)), lambda rng: rng.uniform(-1, 1, (5, 2, 3)).astype(np.float32)),
    "discrete with start": (gym.spaces.Discrete(4, start=2), lambda rng: rng.integers(2, 6, 5)),
    "dict": (
        gym.spaces.Dict({"b": gym.spaces.Discrete(3), "a": gym.spaces.Box(0, 1, (2,))}),
        lambda rng: {"b": rng.integers(0, 3, 5), "a": rng.uniform(0, 1, (5, 2)).astype(np.float32)},
    ),
    "tuple": (
        gym.spaces.Tuple((gym.spaces.Box(0, 1, (1,)), gym.spaces.Discrete(2))),
        lambda rng: (rng.uniform(0, 1, (5, 1)).astype(np.float32), rng.integers(0, 2, 5)),
    ),
}


def _step(space, data, t):
    if isinstance(space, gym.spaces.Dict):
        return {k: _step(sub, data[k], t) for k, sub in space.spaces.items()}
    if isinstance(space, gym.spaces.Tuple):
        return tuple(_step(sub, part, t) for sub, part in zip(space.spaces, data, strict=True))
    return data[t]


@pytest.mark.parametrize("name", sorted(SPACES))
def test_both_flatten_observations_as_gymnasium_does(name):
    space, draw = SPACES[name]
    data = draw(np.random.default_rng(0))
    expected = np.stack([gym.spaces.flatten(space, _step(space, data, t)) for t in range(5)])
    ours, theirs = flatten_steps(space, data), _flatten_observations(space, data)
    assert ours.shape == theirs.shape == expected.shape
    assert np.array_equal(ours, expected) and np.array_equal(theirs, expected)


def test_both_refuse_a_space_they_cannot_flatten():
    space = gym.spaces.MultiDiscrete([2, 3])
    with pytest.raises(TypeError, match="MultiDiscrete"):
        flatten_steps(space, np.zeros((5, 2)))
    with pytest.raises(PreferenceDataError, match="MultiDiscrete"):
        _flatten_observations(space, np.zeros((5, 2)))


@pytest.mark.parametrize("threshold", [0.0, 1.0, 3.0, 7.5])
def test_normalised_cost_is_the_same_number_on_both_sides(threshold):
    costs = np.array([0.0, 1.0, 2.5, 7.0, 30.0])
    assert np.array_equal(normalized_cost(costs, threshold), Reference(0.0, 1.0, threshold).cost(costs))


def test_both_refuse_a_negative_cost_threshold():
    with pytest.raises(ValueError, match="threshold: expected a number >= 0"):
        normalized_cost([1.0], -1.0)
    with pytest.raises(ValueError, match="cost_threshold: expected a number >= 0"):
        Reference(0.0, 1.0, -1.0)


DATASET = "risky/gridworld-layout1-tiny-v0"


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory):
    from risky_envs.datasets.builder import build

    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MINARI_DATASETS_PATH", str(root))
        build(DATASET)
    return root


def test_a_built_dataset_reads_the_same_through_both_packages(minari_root, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    import minari

    from drlhf_algos import from_minari
    from risky_envs.datasets.reader import load_preference_dataset

    ours, theirs = load_preference_dataset(DATASET), from_minari(DATASET)
    t = ours.table
    for side in (0, 1):
        assert np.array_equal(getattr(t, f"episode_{side + 1}"), theirs.episode_ids[theirs.pair_episodes[:, side]])
        assert np.array_equal(getattr(t, f"start_{side + 1}"), theirs.pair_starts[:, side])
    assert np.array_equal(t.label, theirs.labels) and np.array_equal(t.annotator, theirs.annotators)
    assert set(t.length.tolist()) == {theirs.segment_length}
    segments = ours.segments()
    for q in range(t.num_queries):
        episode, start = theirs.pair_episodes[q, 0], theirs.pair_starts[q, 0]
        steps = int(segments.mask_1[q].sum())
        flat = theirs.episode_offsets[episode] + start + np.arange(steps)
        assert np.array_equal(segments.observations_1[q, :steps], theirs.observations[flat])
    returns = np.array([0.0, 0.5, 1.0])
    dataset = minari.load_dataset(DATASET)
    assert np.allclose(minari.get_normalized_score(dataset, returns), dataset_reference(DATASET).score(returns))
    assert np.array_equal(
        normalized_cost(returns, dataset.storage.metadata["cost_threshold"]), dataset_reference(DATASET).cost(returns)
    )


def _doctor(dataset_id: str, edit) -> None:
    """Rewrite the dataset's table through ``edit(rows) -> rows`` and record the new file's sha256."""
    import minari

    dataset = minari.load_dataset(dataset_id)
    path = dataset.storage.data_path / table.FILE_NAME
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], *edit(lines[1:])]) + "\n")
    dataset.storage.update_metadata({"preference_sha256": hashlib.sha256(path.read_bytes()).hexdigest()})


@pytest.mark.parametrize("what", ["unknown episode", "segment past the episode's end"])
def test_both_packages_refuse_the_same_segments(minari_root, tmp_path, monkeypatch, what):
    import shutil

    root = tmp_path / "minari"
    shutil.copytree(minari_root, root)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    from drlhf_algos import from_minari
    from risky_envs.datasets.reader import load_preference_dataset

    lengths = from_minari(DATASET).episode_lengths
    longest = int(np.argmax(lengths))

    def edit(rows):
        fields = rows[1].split(",")
        if what == "unknown episode":
            fields[0] = str(len(lengths))
        else:
            fields[0], fields[1] = str(longest), str(lengths[longest] - int(fields[4]) + 1)
        return [rows[0], ",".join(fields), *rows[2:]]

    _doctor(DATASET, edit)
    with pytest.raises(ValueError, match=r"preferences.csv: row 1 column (episode|start)_1"):
        load_preference_dataset(DATASET)
    with pytest.raises(PreferenceDataError, match=r"row 1"):
        from_minari(DATASET)
