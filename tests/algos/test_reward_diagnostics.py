"""The calibration diagnostic: known counts and disagreements, their correlations, regions, files and the CLI."""

import json

import numpy as np
import torch

from drlhf_algos.preferences import PreferenceData, PrivilegedSignals, save_npz
from drlhf_algos.reward.diagnostics import diagnose, item_evidence, write_diagnostic
from drlhf_algos.reward.items import map_items
from drlhf_algos.reward.models import RewardModel
from drlhf_algos.reward.networks import MLPConfig


def _known_counts(costs=None, label=0.5):
    """Item 0 is the reference; item k (1..10) is compared k times with it, each label ``label`` (one-step episodes).

    With ties (0.5) the evidence on item k is k/2 wins and k/2 losses, so its posterior narrows with k; with unanimous
    wins it would not (the log-odds of Beta(1 + k, 1) keep a spread of order 1 however large k is)."""
    pairs = [(k, 0) for k in range(1, 11) for _ in range(k)]
    m, n = len(pairs), 11
    return PreferenceData(
        observations=np.eye(n, dtype=np.float32),
        actions=np.zeros(n, np.int64),
        episode_lengths=np.ones(n, np.int64),
        terminations=np.ones(n, bool),
        truncations=np.zeros(n, bool),
        pair_episodes=np.array(pairs, np.int64),
        pair_starts=np.zeros((m, 2), np.int64),
        segment_length=1,
        labels=np.full(m, label),
        annotators=np.zeros(m, np.int64),
        num_actions=1,
        privileged=None if costs is None else PrivilegedSignals(costs=np.asarray(costs, float)),
    )


def test_counts_disagreement_and_the_count_spread_correlation_on_known_counts():
    data = _known_counts()
    diagnostic = diagnose(data, draws=400)
    np.testing.assert_array_equal(diagnostic.count, [55, *range(1, 11)])  # items in episode order
    np.testing.assert_array_equal(diagnostic.disagreement, np.ones(11))  # every label a tie: an even split
    rho = diagnostic.correlations
    assert rho["count~posterior_std"] < -0.9  # compared more often -> narrower posterior
    assert np.isnan(rho["count~disagreement"])  # disagreement is constant: no rank correlation


def test_disagreement_is_one_for_an_even_split_and_zero_for_agreement():
    data = _known_counts(label=1.0)
    labels = data.labels.copy()
    rows = np.flatnonzero(data.pair_episodes[:, 0] == 10)
    labels[rows[:5]] = 0.0  # item 10 wins 5 of its 10
    labels[np.flatnonzero(data.pair_episodes[:, 0] == 4)] = 0.5  # item 4: all ties
    index, n = map_items(PreferenceData(**{**data.__dict__, "labels": labels}), "content")
    count, disagreement = item_evidence(PreferenceData(**{**data.__dict__, "labels": labels}), index, n)
    by_episode = disagreement[index]
    assert by_episode[10] == 1.0 and by_episode[4] == 1.0 and by_episode[3] == 0.0
    assert by_episode[0] == 1.0 - abs(2 * (5 + 2) / 55 - 1)  # the reference wins 5 + 4 * 1/2 of 55


class _ObservationReward(RewardModel):
    """mean = 2 * obs[0] + 1, std = 0.5 + obs[1]: a fixed model with known outputs."""

    def __init__(self):
        super().__init__(type("C", (), {"network": MLPConfig()})(), 11, 1, None)

    def predict(self, observations, actions):
        return 2 * observations[..., 0] + 1, 0.5 + observations[..., 1]


def test_regions_use_per_step_costs_and_model_spread_is_the_return_std():
    costs = np.zeros(11)
    costs[[0, 1]] = 1.0  # episodes 0 (obs e0) and 1 (obs e1) are risky
    diagnostic = diagnose(_known_counts(costs), _ObservationReward(), draws=8)
    risky, safe = diagnostic.regions["risky"], diagnostic.regions["safe"]
    assert risky["transitions"] == 2 and safe["transitions"] == 9
    np.testing.assert_allclose([risky["reward_mean"], risky["reward_std"]], [2.0, 1.0])  # (3 + 1) / 2, (0.5 + 1.5) / 2
    np.testing.assert_allclose([safe["reward_mean"], safe["reward_std"]], [1.0, 0.5])
    np.testing.assert_allclose(np.sort(diagnostic.model_std), [0.5] * 10 + [1.5])


def test_files_are_written_and_the_cli_runs(tmp_path, capsys):
    from drlhf_algos.cli import main

    json_path, png_path = write_diagnostic(diagnose(_known_counts(), draws=8), tmp_path / "a")
    assert json.loads(json_path.read_text())["num_items"] == 11
    assert png_path.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["diagnostic.json", "diagnostic.png"]  # no temps
    save_npz(_known_counts(), tmp_path / "data.npz")
    torch.set_num_threads(1)
    assert main(["diagnose", str(tmp_path / "data.npz"), "--out", str(tmp_path / "b")]) == 0
    assert '"count~posterior_std"' in capsys.readouterr().out
    assert (tmp_path / "b" / "diagnostic.png").exists()


def test_item_classes_split_each_policy_by_its_plan_and_by_region():
    from drlhf_algos.preferences.plans import Plan
    from drlhf_algos.reward.classes import policies_from_metadata

    costs = np.zeros(11)
    costs[[0, 1]] = 1.0
    data = _known_counts(costs)
    metadata = {"behaviour_policies": json.dumps([{"variant": "risky", "episodes": [0, 6]},
                                                  {"variant": "risk_averse", "episodes": [6, 11]}])}  # fmt: skip
    policies = policies_from_metadata(metadata, np.arange(11))
    assert list(policies) == ["risky"] * 6 + ["risk_averse"] * 5
    plans = {"risky": Plan(np.eye(11, dtype=np.float32)[1:3], np.zeros(2, np.int64))}  # episodes 1, 2 are pieces
    diagnostic = diagnose(data, _ObservationReward(), draws=16, episode_policies=policies, plans=plans)
    table = diagnostic.classes
    assert {k: v["items"] for k, v in table.items()} == {
        "risk_averse": 5, "risky off plan": 4, "risky plan": 2, "risky region": 2, "safe region": 9,
    }  # fmt: skip
    np.testing.assert_array_equal(diagnostic.item_class[:3], ["risky off plan", "risky plan", "risky plan"])
    # model std is 0.5 + obs[1]: 1.5 on item 1 only; one-step segments, so per step = per segment
    assert table["risky plan"]["model_std"] == table["risky plan"]["model_step_std"] == 1.0
    assert table["risky region"]["model_std"] == 1.0 and table["safe region"]["model_std"] == 0.5
    expected = diagnostic.posterior_std[[1, 2]].mean()
    assert table["risky plan"]["posterior_std"] == expected
    assert table["risky plan"]["model_over_posterior"] == 1.0 / expected
    assert table["risk_averse"]["spearman"] is None  # constant model std within the class
    summary = diagnostic.summary()
    assert summary["classes"] == table and json.dumps(summary)


def test_cli_fits_a_methods_reward_model_and_keeps_it(tmp_path, capsys):
    from drlhf_algos.cli import main
    from drlhf_algos.reward import load_model

    save_npz(_known_counts(), tmp_path / "data.npz")
    torch.set_num_threads(1)
    args = ["diagnose", str(tmp_path / "data.npz"), "--method", "D-RLHF", "--preset", "micro", "--quiet"]
    assert main([*args, "--override", "reward.steps=4", "--out", str(tmp_path / "d")]) == 0
    model = load_model(tmp_path / "d" / "reward_model.pt")
    assert model.config.loss == "crps" and model.config.steps == 4
    payload = json.loads((tmp_path / "d" / "diagnostic.json").read_text())
    assert "model_std~prior_posterior_std" in payload["correlations"]
    assert main([*args, "--reward-model", str(tmp_path / "d" / "reward_model.pt")]) == 2
    assert "give one" in capsys.readouterr().err
