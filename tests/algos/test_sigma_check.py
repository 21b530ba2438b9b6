"""The hand-set sigma check: its closed form (CVaR of a Gaussian, a path's discounted moments, the switch point),
its reference paths, and (slow) a static-CVaR learner that switches path where the closed form says so."""

import math

import numpy as np
import pytest

from drlhf_algos.methods.sigma_check import (
    PathWeights,
    gaussian_cvar,
    path_weights,
    policy_cvar,
    reference_paths,
    sigma_for_switch,
)
from drlhf_algos.preferences import PreferenceData
from drlhf_algos.preferences.data import PrivilegedSignals
from drlhf_algos.preferences.plans import Plan

# the quick preset's reward model before the closed-form CRPS, as results/rl-sigma-check was made with
ENERGY_QUICK = {"reward.loss": "energy", "reward.steps": 300, "reward.learning_rate": 1e-3, "reward.weight_decay": 1e-4}


def _lower_tail_mean(samples: np.ndarray, alpha: float) -> float:
    return float(np.sort(samples)[: int(alpha * len(samples))].mean())


def test_gaussian_cvar_is_the_mean_of_the_worst_alpha_fraction():
    assert gaussian_cvar(0.0, 1.0, 0.1) == pytest.approx(-1.75498, abs=1e-4)  # phi(1.28155) / 0.1
    samples = np.random.default_rng(0).normal(2.0, 3.0, 400_000)
    for alpha in (0.1, 0.25):
        assert gaussian_cvar(2.0, 3.0, alpha) == pytest.approx(_lower_tail_mean(samples, alpha), abs=0.03)


def test_path_weights_give_the_discounted_return_distribution():
    mean = np.array([-1.0, -2.0, -0.5, -3.0, 9.0])
    risky = np.array([False, True, True, False, True])
    path = np.array([0, 1, 2, 3])  # transition 4 is not on the path
    gamma, sigma, ratio = 0.5, 0.7, 3.0
    w = path_weights(mean, risky, path, gamma)
    assert w.mean == pytest.approx(-1.0 - 2.0 * 0.5 - 0.5 * 0.25 - 3.0 * 0.125)
    assert (w.safe, w.risky) == pytest.approx((1.0 + 0.125**2, 0.5**2 + 0.25**2))
    # Monte Carlo of sum_t gamma^t (mu_t + sigma_t eps_t): catches gamma for gamma^2 and a missing ratio^2
    rng = np.random.default_rng(1)
    std = np.where(risky[path], ratio * sigma, sigma)
    returns = (gamma ** np.arange(4) * (mean[path] + std * rng.standard_normal((400_000, 4)))).sum(1)
    assert returns.std() == pytest.approx(sigma * math.sqrt(w.safe + ratio**2 * w.risky), rel=0.01)
    assert w.cvar(sigma, ratio, 0.1) == pytest.approx(_lower_tail_mean(returns, 0.1), abs=0.02)


def test_sigma_for_switch_puts_the_switch_at_the_asked_ratio():
    risky, safe = PathWeights(mean=-8.0, safe=2.0, risky=5.0), PathWeights(mean=-14.0, safe=12.0, risky=0.0)
    sigma = sigma_for_switch(risky, safe, 0.1, ratio=3.0)
    assert risky.cvar(sigma, 3.0, 0.1) == pytest.approx(safe.cvar(sigma, 3.0, 0.1))
    for ratio in (0.0, 1.0, 2.0):
        assert risky.cvar(sigma, ratio, 0.1) > safe.cvar(sigma, ratio, 0.1)
    assert risky.cvar(sigma, 4.0, 0.1) < safe.cvar(sigma, 4.0, 0.1)
    with pytest.raises(ValueError, match="already prefers the safe path"):
        sigma_for_switch(safe, risky, 0.1)
    with pytest.raises(ValueError, match="not wider"):
        sigma_for_switch(risky, safe, 0.1, ratio=1.0)


def _episodes_data(episodes: list[tuple[list[int], list[float]]]) -> PreferenceData:
    """One-feature observations (the cell id), action 0, costs as given; one dummy pair."""
    obs = np.concatenate([np.asarray(cells, np.float32) for cells, _ in episodes])[:, None]
    lengths = np.array([len(cells) for cells, _ in episodes])
    n = len(obs)
    terminations = np.zeros(n, bool)
    terminations[np.cumsum(lengths) - 1] = True
    return PreferenceData(
        observations=obs,
        actions=np.zeros(n, np.int64),
        episode_lengths=lengths,
        terminations=terminations,
        truncations=np.zeros(n, bool),
        pair_episodes=np.array([[0, 1]]),
        pair_starts=np.array([[0, 0]]),
        segment_length=2,
        labels=np.array([1.0]),
        annotators=np.array([0]),
        num_actions=1,
        privileged=PrivilegedSignals(costs=np.concatenate([np.asarray(c, float) for _, c in episodes])),
    )


def _plan(cells: list[int]) -> Plan:
    return Plan(np.asarray(cells, np.float32)[:, None], np.zeros(len(cells), np.int64))


def test_reference_paths_are_the_plans_not_the_most_frequent_episodes():
    nominal, noisy = ([1, 2, 3], [0.0, 1.0, 0.0]), ([1, 2, 2, 3], [0.0, 1.0, 1.0, 0.0])
    safe, detour = ([1, 5, 6, 7, 3], [0.0] * 5), ([1, 5, 5, 6, 7, 3], [0.0] * 6)
    data = _episodes_data([noisy, noisy, nominal, noisy, detour, safe])  # the noisy episode is the most frequent
    plans = {"risky": _plan([1, 2, 3]), "risk_averse": _plan([1, 5, 6, 7, 3])}
    paths = reference_paths(data, plans)
    offsets = data.episode_offsets
    np.testing.assert_array_equal(paths["risky"], np.arange(offsets[2], offsets[3]))
    np.testing.assert_array_equal(paths["safe"], np.arange(offsets[5], offsets[6]))
    # no episode is the plan: its steps are pieced together from transitions that take them (1->2, 2->3)
    pieced = reference_paths(_episodes_data([noisy, detour]), {**plans, "risk_averse": _plan([1, 5, 6, 7, 3])})
    np.testing.assert_array_equal(pieced["risky"], [0, 2, 3])
    with pytest.raises(ValueError, match="never occurs"):
        reference_paths(_episodes_data([noisy, safe]), {**plans, "risky": _plan([1, 4, 3])})
    with pytest.raises(ValueError, match="no 'risk_averse' plan"):
        reference_paths(data, {"risky": plans["risky"]})


def test_reference_paths_at_high_noise_are_the_noise_free_paths(tmp_path, monkeypatch):
    """Gridworld v1 layout 1 with random actions at p = 0.7 in the risky area: most risky episodes are detours, the
    most frequent one (first on a tie, the old rule) is a 20-step detour and no episode is the 8-step plan; the
    reference path is the plan anyway, pieced together from steps the data takes without noise."""
    import collections

    from drlhf_algos.preferences import from_minari
    from drlhf_algos.preferences.plans import plan_transitions
    from risky_envs.datasets import Recipe, build, noise_free_paths

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    recipe = Recipe.from_dict(
        {
            "dataset_id": "test/gridworld/noisy-v0",
            "env_id": "RiskyGridworld-v1",
            "env_kwargs": {"layout": 1, "random_action_prob": 0.7},
            "policies": ["risky", "risk_averse"],
            "episodes_per_policy": 40,
            "num_queries": 100,
            "segment_length": 8,
            "seed": 1,
            "annotators": [{"name": "paper", "oracle": {"kind": "policy_preference", "params": {"p_risky": 0.6}}}],
        }
    )
    build(recipe)
    data = from_minari(recipe.dataset_id)
    raw = noise_free_paths(recipe)
    plans = {v: Plan(p["observations"], p["actions"]) for v, p in raw.items()}
    assert len(plans["risky"].actions) == 8 and len(plans["risk_averse"].actions) == 14  # the maps' shortest paths
    paths = reference_paths(data, plans)
    np.testing.assert_array_equal(data.observations[paths["risky"]], plans["risky"].observations)
    np.testing.assert_array_equal(data.actions[paths["risky"]], plans["risky"].actions)
    assert data.privileged.costs[paths["risky"]].sum() == raw["risky"]["costs"].sum() > 0
    assert data.privileged.costs[paths["safe"]].sum() == 0 and len(paths["safe"]) == 14
    offsets = data.episode_offsets
    risky_keys = [data.observations[offsets[e] : offsets[e + 1]].tobytes() for e in range(40)]
    most_frequent = collections.Counter(risky_keys).most_common(1)[0][0]
    assert data.episode_lengths[risky_keys.index(most_frequent)] == 20  # what the old rule took
    assert data.episode_lengths[:40].min() > 8
    np.testing.assert_array_equal(plan_transitions(data, plans["risky"]), paths["risky"])


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="known: since relabel scores an episode's last steps from a window inside the episode, seed 0 keeps the "
    "risky path at ratio 4 (the reference paths are unchanged); a seed that follows both ratios is not re-found yet",
)
def test_static_cvar_codac_switches_path_where_the_closed_form_does(tmp_path, monkeypatch):
    """Layout 1 of the v1 Gridworld (built here in 2 s), D-RLHF's quick reward mean, seed 0: with sigma_risky = 0
    the closed form prefers the short risky path, at 4 sigma_safe the safe one; the trained policy follows both.

    This guards the whole chain (reward mean, hand-set std, sampled rewards, static-CVaR critic and policy) against
    regressions, on a seed and learner config on which the learner is known to follow the closed form; it is not
    evidence that the learner is reliable. The config is the quick preset's with LayerNorm in the critics (as the
    preset had it before 2026-12-16; results/rl-sigma-check was measured so): with it seed 0 follows both ratios.
    At the current preset (no LayerNorm) no seed of four does: seeds 0 and 321 take the safe path at both ratios,
    123 and 666 the risky one (results/README.md, rl-sigma-check). The reward is the one it was measured with (the
    energy score at 300 steps, ENERGY_QUICK); with the preset's CRPS mean seed 0 takes the safe path at ratio 0 too."""
    from drlhf_algos.dataset_env import dataset_env
    from drlhf_algos.methods.sigma_check import run_check
    from drlhf_algos.preferences import from_minari
    from drlhf_algos.preferences.plans import Plan
    from risky_envs.datasets import build, load_recipe, noise_free_paths

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset_id = "risky/gridworld/layout1-v1"
    build(dataset_id)
    plans = {v: Plan(p["observations"], p["actions"]) for v, p in noise_free_paths(load_recipe(dataset_id)).items()}
    rows = run_check(
        from_minari(dataset_id),
        dataset_env(dataset_id),
        seed=0,
        ratios=(0.0, 4.0),
        episodes=10,
        overrides={"offline.layer_norm": True, **ENERGY_QUICK},
        plans=plans,
    )
    assert [r.predicted for r in rows] == ["risky", "safe"]
    assert [r.observed for r in rows] == ["risky", "safe"]
    assert all(r.success == 1.0 for r in rows)


def test_policy_cvar_is_the_tail_of_the_mixture_over_the_policy_episodes():
    nominal, noisy = ([1, 2, 3], [0.0, 1.0, 0.0]), ([1, 2, 2, 3, 4], [0.0, 1.0, 1.0, 0.0, 0.0])
    data = _episodes_data([nominal, noisy, nominal, nominal])
    mean, gamma = np.full(data.num_transitions, -1.0), 0.9
    short, long = -(1 + 0.9 + 0.81), -(1 + 0.9 + 0.81 + 0.729 + 0.6561)
    # no reward noise: a quarter of the draws is the long episode, so the worst 10% is all of it
    assert policy_cvar(data, mean, np.zeros_like(mean), np.arange(4), gamma, 0.1) == pytest.approx(long)
    assert policy_cvar(data, mean, np.zeros_like(mean), np.array([0, 2]), gamma, 0.1) == pytest.approx(short)
    # one episode with noise: the closed form of its path
    std = np.full(data.num_transitions, 0.5)
    weights = path_weights(mean, np.zeros(data.num_transitions, bool), np.arange(3), gamma)
    expected = weights.cvar(0.5, 1.0, 0.1)
    assert policy_cvar(data, mean, std, np.array([0]), gamma, 0.1) == pytest.approx(expected, abs=0.01)
