"""One cell of the phase diagram: per-step moments from item posteriors (a tabular mean, two poolings of the
variance) and the closed-form preferences of expectation and CVaR, on hand-made cases with known answers."""

import numpy as np
import pytest

from drlhf_algos.methods.phase_cell import cell_rows, step_moments
from drlhf_algos.methods.sigma_check import gaussian_cvar
from drlhf_algos.preferences import PreferenceData
from drlhf_algos.reward.items import map_items


def _data(episodes: list[list[int]], pairs: list[tuple[int, int, int, int]], segment_length: int) -> PreferenceData:
    """Observations are the cell ids, every action 0; ``pairs``: (episode, start, episode, start)."""
    obs = np.concatenate([np.asarray(cells, np.float32) for cells in episodes])[:, None]
    lengths = np.array([len(cells) for cells in episodes])
    terminations = np.zeros(len(obs), bool)
    terminations[np.cumsum(lengths) - 1] = True
    rows = np.asarray(pairs)
    return PreferenceData(
        observations=obs,
        actions=np.zeros(len(obs), np.int64),
        episode_lengths=lengths,
        terminations=terminations,
        truncations=np.zeros(len(obs), bool),
        pair_episodes=rows[:, [0, 2]],
        pair_starts=rows[:, [1, 3]],
        segment_length=segment_length,
        labels=np.full(len(rows), 0.5),
        annotators=np.zeros(len(rows), np.int64),
        num_actions=1,
    )


def test_step_moments_fit_a_tabular_mean_and_pool_the_variance_per_item_or_per_state_action():
    # cells 1..4; segments of length 2 and a 1-step episode, so the design has full rank
    data = _data([[1, 2, 3], [1, 4, 3], [3]], [(0, 0, 1, 0), (0, 1, 1, 1), (2, 0, 0, 0)], 2)
    index, n = map_items(data, "content")
    true = {1: -1.0, 2: -0.5, 3: -2.0, 4: -0.25}
    seg = data.segments
    begin = data.episode_offsets[seg.episodes] + seg.starts
    stop = np.minimum(begin + 2, data.episode_offsets[seg.episodes + 1])
    cells = data.observations[:, 0].astype(int)
    first = {int(i): s for s, i in reversed(list(enumerate(index)))}
    item_mean = np.array([sum(true[c] for c in cells[begin[first[i]] : stop[first[i]]]) for i in range(n)])
    item_var = np.arange(1, n + 1, dtype=float) * 0.1
    mean, stds = step_moments(data, index, n, item_mean, item_var)
    np.testing.assert_allclose(mean, [true[c] for c in cells], atol=1e-9)
    # per item: a transition's variance is the mean of var_item / steps over the segments that cover it
    expect = np.zeros(data.num_transitions)
    cover = np.zeros(data.num_transitions)
    for s in range(len(index)):
        expect[begin[s] : stop[s]] += item_var[index[s]] / (stop[s] - begin[s])
        cover[begin[s] : stop[s]] += 1
    assert cover.min() > 0  # every transition is covered here
    np.testing.assert_allclose(stds["item"] ** 2, expect / cover)
    # per (state, action): the same variance averaged over every transition of that cell
    for c in true:
        at = cells == c
        np.testing.assert_allclose(stds["state_action"][at] ** 2, (expect / cover)[at].mean())


def test_cell_rows_give_closed_form_preferences_and_call_the_disagreement_decisive():
    # risky path: 2 steps of -1 with std 3 each; safe path: 4 steps of -1 with std 0.1; gamma 1
    data = _data([[1, 2], [5, 6, 7, 8]], [(0, 0, 1, 0)], 2)
    mean = -np.ones(6)
    std = np.array([3.0, 3.0, 0.1, 0.1, 0.1, 0.1])
    paths = {"risky": np.array([0, 1]), "safe": np.array([2, 3, 4, 5])}
    policies = {"risky": np.array([0]), "safe": np.array([1])}
    rows = cell_rows(data, mean, {"item": std}, paths, policies, gamma=1.0, alpha=0.1)
    assert {(r["normalisation"], r["target"]) for r in rows} == {
        (m, t) for m in ("cost", "standardise", "none") for t in ("paths", "policies")
    }
    none = next(r for r in rows if r["normalisation"] == "none" and r["target"] == "paths")
    assert none["expectation_risky"] == pytest.approx(-2.0) and none["expectation_safe"] == pytest.approx(-4.0)
    assert none["cvar_risky"] == pytest.approx(gaussian_cvar(-2.0, 3.0 * np.sqrt(2), 0.1))
    assert none["cvar_safe"] == pytest.approx(gaussian_cvar(-4.0, 0.2, 0.1))
    assert (none["expectation_prefers"], none["cvar_prefers"], none["decisive"]) == ("risky", "safe", True)
    # the whole-return rows of one-episode policies are the same Gaussians (by Monte Carlo)
    policy = next(r for r in rows if r["normalisation"] == "none" and r["target"] == "policies")
    assert policy["cvar_risky"] == pytest.approx(none["cvar_risky"], abs=0.05)
    assert policy["decisive"]
    # a constant mean has std 0: the normaliser keeps scale 1 and only shifts, so "standardise" (offset = mean -1)
    # turns every step reward to 0 and expectation no longer prefers the short path
    standard = next(r for r in rows if r["normalisation"] == "standardise" and r["target"] == "paths")
    assert standard["expectation_risky"] == pytest.approx(0.0) and standard["expectation_safe"] == pytest.approx(0.0)
    assert standard["cvar_prefers"] == "safe" and not standard["decisive"]


def test_phase_cell_on_a_noisy_gridworld_keeps_the_plan_items_posterior(tmp_path, monkeypatch):
    """Gridworld v1 layout 1 at noise p = 0.3: the risky plan is one 8-step item, so with gamma 1, per-item pooling
    and no normalisation its path return is that item's posterior exactly; the noisy detours' items are wider than
    the plan's; sigma = 0 leaves CVaR equal to the expectation on the paths."""
    import minari

    from drlhf_algos.methods.phase_cell import phase_cell
    from drlhf_algos.preferences import from_minari
    from drlhf_algos.preferences.plans import Plan
    from drlhf_algos.reward.classes import policies_from_metadata
    from risky_envs.datasets import Recipe, build, noise_free_paths

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    recipe = Recipe.from_dict(
        {
            "dataset_id": "test/gridworld/phase-v0",
            "env_id": "RiskyGridworld-v1",
            "env_kwargs": {"layout": 1, "random_action_prob": 0.3},
            "policies": ["risky", "risk_averse"],
            "episodes_per_policy": 30,
            "num_queries": 300,
            "segment_length": 8,
            "seed": 2,
            "annotators": [{"name": "paper", "oracle": {"kind": "policy_preference", "params": {"p_risky": 0.6}}}],
        }
    )
    build(recipe)
    data = from_minari(recipe.dataset_id)
    policies = policies_from_metadata(minari.load_dataset(recipe.dataset_id).storage.metadata, data.episode_ids)
    plans = {v: Plan(p["observations"], p["actions"]) for v, p in noise_free_paths(recipe).items()}
    report = phase_cell(data, plans, policies, gamma=1.0, alpha=0.1, draws=16)
    spread = report.spread
    assert spread["risky plan"]["items"] == 1
    assert spread["risky off plan"]["posterior_std"] > 2 * spread["risky plan"]["posterior_std"]
    rows = {(r["pooling"], r["normalisation"], r["target"]): r for r in report.rows}
    item = rows["item", "none", "paths"]
    path_std = (item["expectation_risky"] - item["cvar_risky"]) / -gaussian_cvar(0.0, 1.0, 0.1)
    assert path_std == pytest.approx(spread["risky plan"]["posterior_std"], rel=1e-6)
    for pooling in ("item", "state_action"):  # the mean is one tabular fit, whatever the pooling
        assert rows[pooling, "cost", "paths"]["expectation_safe"] == pytest.approx(
            rows["zero", "cost", "paths"]["expectation_safe"]
        )
    zero = rows["zero", "standardise", "paths"]
    assert zero["cvar_risky"] == pytest.approx(zero["expectation_risky"]) and not zero["sigma_decides"]


def test_cli_writes_the_cell_and_names_a_bad_plans_file(tiny_gridworld_root, tmp_path, monkeypatch):
    import json

    from drlhf_algos.cli import main
    from risky_envs.datasets import noise_free_paths
    from risky_envs.datasets.plans import write_plans
    from risky_envs.datasets.recipe import load_recipe

    tiny = "risky/gridworld-layout1-tiny-v0"  # tiny_gridworld_root's dataset
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tiny_gridworld_root))
    plans = write_plans(noise_free_paths(load_recipe(tiny)), tmp_path / "plans.npz")
    out = tmp_path / "cell.json"
    assert main(["phase-cell", tiny, "--plans", str(plans), "--draws", "4", "--out", str(out)]) == 0
    cell = json.loads(out.read_text())
    assert (cell["gamma"], cell["alpha"]) == (0.99, 0.1)  # D-RLHF's quick learner
    assert len(cell["rows"]) == 3 * 3 * 2  # (zero, item, state_action) x (cost, standardise, none) x two targets
    assert set(cell["decisive"]) == {
        f"{r['pooling']}/{r['normalisation']}/{r['target']}" for r in cell["rows"] if r["decisive"]
    }
    assert main(["phase-cell", tiny, "--plans", str(tmp_path / "missing.npz")]) == 2
