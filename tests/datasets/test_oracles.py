"""Statistics and rules of each simulated annotator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from risky_envs.oracles import (
    BPrefTeacher,
    Crowd,
    PolicyPreferenceOracle,
    ReturnThresholdOracle,
    Segment,
    bpref_teacher,
)


def seg(rewards, costs=None, policy="risky") -> Segment:
    rewards = np.asarray(rewards, dtype=np.float64)
    costs = np.zeros_like(rewards) if costs is None else np.asarray(costs, dtype=np.float64)
    return Segment(rewards, costs, policy)


def within_binomial(successes: int, n: int, p: float, z: float = 4.5) -> bool:
    return abs(successes - n * p) <= z * math.sqrt(n * p * (1 - p))


class Constant:
    """An oracle that always answers ``value`` (to trace which annotator answered)."""

    def __init__(self, value):
        self.value = value

    def label(self, s1, s2, rng):
        return self.value

    @property
    def params(self):
        return {"kind": "constant", "value": self.value}


def test_risky_beats_averse_at_the_paper_rate_in_either_position():
    oracle, rng, n = PolicyPreferenceOracle(0.6), np.random.default_rng(0), 4000
    risky, averse = seg([0.0], policy="risky"), seg([0.0], policy="risk_averse")
    first = [oracle.label(risky, averse, rng) for _ in range(n)]
    second = [oracle.label(averse, risky, rng) for _ in range(n)]
    assert set(first) | set(second) <= {0.0, 1.0}
    assert within_binomial(int(sum(first)), n, 0.6)
    assert within_binomial(int(n - sum(second)), n, 0.6)
    assert not within_binomial(int(sum(first)), n, 0.5)  # the test can tell 0.6 from a fair coin


def test_soft_policy_labels_are_the_probability_itself():
    oracle, rng = PolicyPreferenceOracle(0.6, soft=True), np.random.default_rng(0)
    risky, averse = seg([0.0], policy="risky"), seg([0.0], policy="risk_averse")
    assert oracle.label(risky, averse, rng) == 0.6 and oracle.label(averse, risky, rng) == pytest.approx(0.4)


def test_same_policy_pairs_are_ties():
    oracle, rng = PolicyPreferenceOracle(0.6), np.random.default_rng(1)
    for policy in ("risky", "risk_averse"):
        assert oracle.label(seg([5.0], policy=policy), seg([0.0], policy=policy), rng) == 0.5


def test_policy_oracle_rejects_a_probability_outside_unit_interval():
    with pytest.raises(ValueError, match="p_risky"):
        PolicyPreferenceOracle(1.5)


@pytest.mark.parametrize(
    ("r1", "c1", "r2", "c2", "expected"),
    [
        ([20.0], [0], [5.0], [1], 1.0),  # return gap 15 > 10: higher return wins despite fewer risky steps
        ([5.0], [1], [20.0], [0], 0.0),
        ([5.0, 5.0], [1, 1], [12.0, 0.0], [0, 0], 1.0),  # gap 2 <= 10: more risky steps win
        ([12.0], [0], [5.0], [1], 0.0),
        ([0.0], [1], [10.0], [0], 1.0),  # gap exactly 10 is not "more than t"
        ([3.0], [1], [4.0], [1], 0.5),  # same risky steps inside the margin: tie
    ],
)
def test_return_threshold_rule(r1, c1, r2, c2, expected):
    assert ReturnThresholdOracle(10.0).label(seg(r1, c1), seg(r2, c2), None) == expected


def test_risk_averse_threshold_annotator_prefers_fewer_risky_steps():
    oracle = ReturnThresholdOracle(10.0, prefer_risky=False)
    assert oracle.label(seg([5.0], [1]), seg([6.0], [0]), None) == 0.0
    assert oracle.label(seg([30.0], [1]), seg([6.0], [0]), None) == 1.0


def _pairs(n, rng):
    """Random segment pairs with returns of varied gaps (length 5)."""
    return [(seg(rng.normal(0.2, 1.0, 5)), seg(rng.normal(0.0, 1.0, 5))) for _ in range(n)]


def _better(s1, s2):
    return float(s1.ret > s2.ret)


class ReturnOracle:
    """Perfectly rational on returns (B-Pref's scripted teacher)."""

    def label(self, s1, s2, rng):
        return 0.5 if s1.ret == s2.ret else _better(s1, s2)

    @property
    def params(self):
        return {"kind": "return"}


def test_bpref_oracle_preset_is_the_base_oracle():
    teacher, rng = bpref_teacher("oracle", ReturnOracle()), np.random.default_rng(2)
    for s1, s2 in _pairs(200, rng):
        assert teacher.label(s1, s2, rng) == _better(s1, s2)


def test_bpref_mistake_flips_one_label_in_ten():
    teacher, rng, n = bpref_teacher("mistake", ReturnOracle()), np.random.default_rng(3), 4000
    flips = sum(teacher.label(s1, s2, rng) != _better(s1, s2) for s1, s2 in _pairs(n, rng))
    assert within_binomial(flips, n, 0.1)


def test_bpref_noisy_teacher_follows_bradley_terry_on_returns():
    teacher, rng = bpref_teacher("noisy", ReturnOracle()), np.random.default_rng(4)
    s1, s2 = seg([1.0, 0.5]), seg([0.2, 0.0])  # gap 1.3 -> p = sigmoid(1.3)
    n = 4000
    wins = sum(teacher.label(s1, s2, rng) for _ in range(n))
    assert within_binomial(int(wins), n, 1 / (1 + math.exp(-1.3)))


def test_bpref_skip_drops_queries_whose_best_return_is_below_the_threshold():
    teacher, rng = bpref_teacher("skip", ReturnOracle(), return_scale=10.0), np.random.default_rng(5)
    pairs = _pairs(500, rng)
    answers = [teacher.label(s1, s2, rng) for s1, s2 in pairs]
    expected_skips = [max(s1.ret, s2.ret) < 1.0 for s1, s2 in pairs]
    assert [a is None for a in answers] == expected_skips
    assert 0 < sum(expected_skips) < len(pairs)


def test_bpref_equal_labels_close_returns_as_ties():
    teacher, rng = bpref_teacher("equal", ReturnOracle(), return_scale=10.0), np.random.default_rng(6)
    for s1, s2 in _pairs(500, rng):
        label = teacher.label(s1, s2, rng)
        assert label == (0.5 if abs(s1.ret - s2.ret) < 1.0 else _better(s1, s2))


def test_bpref_myopic_teacher_weights_late_steps_more():
    early_gain, late_gain = seg([3.0, 0.0, 0.0, 0.0]), seg([0.0, 0.0, 0.0, 2.5])
    teacher = bpref_teacher("myopic", ReturnOracle())
    # undiscounted 3 > 2.5, but 0.9**3 * 3 = 2.19 < 2.5
    assert ReturnOracle().label(early_gain, late_gain, None) == 1.0
    assert teacher.label(early_gain, late_gain, np.random.default_rng(0)) == 0.0


def test_bpref_wraps_the_paper_oracles():
    teacher = BPrefTeacher(ReturnThresholdOracle(10.0), eps_mistake=1.0)
    assert teacher.label(seg([20.0]), seg([0.0]), np.random.default_rng(0)) == 0.0
    assert teacher.params["base"] == {"kind": "return_threshold", "threshold": 10.0, "prefer_risky": True}


def test_bpref_rejects_bad_arguments():
    with pytest.raises(ValueError, match="gamma"):
        BPrefTeacher(ReturnOracle(), gamma=0.0)
    with pytest.raises(ValueError, match="preset"):
        bpref_teacher("sloppy", ReturnOracle())


def test_crowd_mixes_annotators_in_proportion_and_records_ids():
    crowd = Crowd.of([("a", Constant(1.0), 1.0), ("b", Constant(0.0), 3.0), ("c", Constant(0.5), 0.0)])
    rng, n = np.random.default_rng(7), 4000
    answers = [crowd.label(seg([0.0]), seg([0.0]), rng) for _ in range(n)]
    ids = np.array([a for _, a in answers])
    assert within_binomial(int(np.sum(ids == 0)), n, 0.25)
    assert np.sum(ids == 2) == 0
    # each label came from the annotator whose id is recorded with it
    assert all(label == {0: 1.0, 1: 0.0}[i] for label, i in answers)
    assert [d["name"] for d in crowd.describe()] == ["a", "b", "c"]


def test_crowd_labels_are_reproducible_from_the_seed():
    crowd = Crowd.of([("x", PolicyPreferenceOracle(0.6), 1.0), ("y", PolicyPreferenceOracle(0.4), 1.0)])
    s1, s2 = seg([0.0], policy="risky"), seg([0.0], policy="risk_averse")
    runs = [
        [crowd.label(s1, s2, rng) for _ in range(50)] for rng in (np.random.default_rng(9), np.random.default_rng(9))
    ]
    assert runs[0] == runs[1]


def test_crowd_rejects_bad_weights():
    with pytest.raises(ValueError, match="weights"):
        Crowd.of([("a", Constant(1.0), 0.0)])
