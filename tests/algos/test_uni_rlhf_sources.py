"""``from_uni_rlhf`` on what the clients ship: two-column label files and D4RL ``qlearning_dataset`` arrays."""

import pickle
import warnings

import numpy as np
import pytest

from drlhf_algos.preferences import PreferenceDataError, from_uni_rlhf


def qlearning_dataset(dataset):
    """A small faithful copy of D4RL's ``qlearning_dataset`` (d4rl/__init__.py, timeouts branch,
    ``terminate_on_end=False``): each step with the next row as next observation; timed-out steps and the last
    row are dropped."""
    n = dataset["rewards"].shape[0]
    obs_, next_obs_, action_, done_ = [], [], [], []
    for i in range(n - 1):
        if dataset["timeouts"][i]:  # skip this transition and don't apply terminals on the last step of an episode
            continue
        obs_.append(dataset["observations"][i].astype(np.float32))
        next_obs_.append(dataset["observations"][i + 1].astype(np.float32))
        action_.append(dataset["actions"][i].astype(np.float32))
        done_.append(bool(dataset["terminals"][i]))
    return {
        "observations": np.array(obs_),
        "actions": np.array(action_),
        "next_observations": np.array(next_obs_),
        "terminals": np.array(done_),
    }


def _raw(lengths=(5, 4, 3), terminated=(False, True, False), seed=0):
    """D4RL ``get_dataset()`` arrays: s_0 .. s_{T-1} of each episode, terminals / timeouts on its last step."""
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    terminals, timeouts = np.zeros(n, bool), np.zeros(n, bool)
    ends = np.cumsum(lengths) - 1
    terminals[ends[list(terminated)]] = True
    timeouts[ends[[not t for t in terminated]]] = True
    return {
        "observations": rng.standard_normal((n, 3)),
        "actions": rng.uniform(-1, 1, (n, 2)),
        "rewards": rng.standard_normal(n),
        "terminals": terminals,
        "timeouts": timeouts,
    }


@pytest.mark.filterwarnings("ignore:next_observations not given")
def test_two_column_label_files_as_clean_offline_rlhf_writes_them(tmp_path):
    # fast_track/generate_d4rl_fake_labels.py: pickle.dump of a float64 (Q, 2) array, [1, 0] = segment 1 better
    n = 10
    targets = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.3, 0.7]])
    (tmp_path / "fake_label").write_bytes(pickle.dumps(targets))
    (tmp_path / "indices_1").write_bytes(pickle.dumps(np.array([0, 1, 2, 3], dtype=np.int32)))
    (tmp_path / "indices_2").write_bytes(pickle.dumps(np.array([5, 6, 7, 5], dtype=np.int32)))
    kwargs = dict(observations=np.zeros((n, 2)), actions=np.zeros((n, 1)), terminals=np.eye(n, dtype=bool)[4])
    paths = [tmp_path / "indices_1", tmp_path / "indices_2"]
    data = from_uni_rlhf(*paths, tmp_path / "fake_label", segment_length=2, **kwargs)
    assert data.labels.tolist() == [1.0, 0.0, 0.5, 0.3]
    assert data.pair_episodes.tolist() == [[0, 1]] * 4 and data.pair_starts.tolist() == [[0, 0], [1, 1], [2, 2], [3, 0]]
    with pytest.raises(PreferenceDataError, match=r"labels: row 1 of the \(Q, 2\) labels is \[0.6, 0.6\]"):
        from_uni_rlhf(*paths, [[1, 0], [0.6, 0.6], [0, 1], [1, 0]], segment_length=2, **kwargs)
    with pytest.raises(PreferenceDataError, match=r"labels: value 0.3 at row 3 is not 0, 1 or -1 \(soft labels"):
        from_uni_rlhf(*paths, [0, 1, -1, 0.3], segment_length=2, **kwargs)
    with pytest.raises(PreferenceDataError, match=r"labels: expected \(Q,\) labels 0/1/-1 or \(Q, 2\) targets"):
        from_uni_rlhf(*paths, np.zeros((4, 3)), segment_length=2, **kwargs)


def test_qlearning_dataset_arrays_keep_the_episode_ends_it_hides_and_their_next_observations():
    raw = _raw()
    q = qlearning_dataset(raw)  # 4 rows of episode 0 (timed out), 4 of episode 1 (terminal), 2 of episode 2
    assert q["observations"].shape[0] == 10 and not q["terminals"][3]  # no flag marks the end of episode 0
    common = dict(actions=q["actions"], terminals=q["terminals"], segment_length=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        data = from_uni_rlhf(
            [0, 4], [4, 1], [0, 1], observations=q["observations"], next_observations=q["next_observations"], **common
        )
    assert data.episode_lengths.tolist() == [4, 4, 2]
    assert data.terminations[7] and data.truncations.tolist() == [i in (3, 9) for i in range(10)]
    np.testing.assert_array_equal(data.next_observations(), q["next_observations"])
    # flat 2 .. 4 runs from episode 0 into episode 1: refused, naming the query
    with pytest.raises(PreferenceDataError, match=r"indices_1: query 1's segment \(flat 2 \.\. 4\) crosses"):
        from_uni_rlhf(
            [0, 2], [4, 4], [0, 1], observations=q["observations"], next_observations=q["next_observations"], **common
        )
    # without next observations that boundary is invisible: the same query reads across two episodes
    with pytest.warns(UserWarning, match="1 truncated episode"):
        blind = from_uni_rlhf([0, 2], [4, 4], [0, 1], observations=q["observations"], **common)
    assert blind.episode_lengths.tolist() == [8, 2]


def test_raw_arrays_with_timeouts_derive_next_observations_as_qlearning_dataset_does():
    raw = _raw()
    with pytest.warns(UserWarning, match="2 truncated episode"):
        data = from_uni_rlhf(
            [0, 5],
            [9, 6],
            [-1, 0],
            observations=raw["observations"],
            actions=raw["actions"],
            terminals=raw["terminals"],
            timeouts=raw["timeouts"],
            segment_length=3,
        )
    assert data.episode_lengths.tolist() == [5, 4, 3] and data.labels.tolist() == [0.5, 1.0]
    assert data.truncations.tolist() == [i in (4, 11) for i in range(12)] and data.terminations[8]
    next_obs = data.next_observations()
    q = qlearning_dataset(raw)  # the rows it keeps get the same next observation, except at a terminal step,
    kept = [i for i in range(11) if not raw["timeouts"][i]]  # where it is the next episode's first (never used)
    same = ~raw["terminals"][kept]
    np.testing.assert_array_equal(next_obs[kept][same], q["next_observations"][same])
    np.testing.assert_array_equal(next_obs[[4, 11]], data.observations[[4, 11]])  # no successor: its own
