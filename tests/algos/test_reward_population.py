"""Reward-model seed populations: each seed's model fitted in a population equals its lone fit."""

import numpy as np
import pytest
import torch

from drlhf_algos.preferences import gather_segments
from drlhf_algos.preferences.synthetic import synthetic_preferences
from drlhf_algos.reward import (
    BetaPriorConfig,
    BradleyTerryConfig,
    DistributionalConfig,
    EnsembleConfig,
    MLPConfig,
    TransformerConfig,
    fit_reward_model,
    fit_reward_population,
)
from drlhf_algos.reward.beta_prior import fit_beta_prior, prior_concentrations
from drlhf_algos.reward.distributional_population import fit_beta_prior_population
from drlhf_algos.reward.items import map_items

torch.set_num_threads(1)
TINY_TF = TransformerConfig(d_model=16, num_heads=2, num_layers=1, feedforward_dim=32, dropout=0.0, max_length=16)
TINY_MLP = MLPConfig(hidden_dim=16, num_layers=2)
SEEDS = [0, 3, 11]
STEPS = {"steps": 30, "batch_size": 8, "learning_rate": 3e-3}
# Float rounding of the grouped kernels against nn.TransformerEncoder / nn.Linear, grown over 30 Adam steps
# (rewards of order 1).
ATOL = 1e-4


@pytest.fixture(scope="module")
def data():
    return synthetic_preferences(num_episodes=12, episode_length=11, segment_length=4, num_pairs=60, seed=5)


def _predictions(model, data):
    """Per-step rewards of every segment (each ensemble member's), centred, and the model's std.

    Centred: the preference likelihood is blind to a common shift of the rewards, so its gradient along that
    direction is float rounding, which Adam scales to full-size steps; the shift differs between two lone fits on
    different thread counts just as between a lone fit and a population, and is left out (so an ensemble's std is
    taken over its centred members)."""
    seg = gather_segments(data, np.arange(data.segments.episodes.shape[0]))
    with torch.no_grad():
        mean, std = model.predict(seg.observations, seg.actions)
        if hasattr(model, "member_rewards"):
            mean = model.member_rewards(seg.observations, seg.actions)
    centred = mean - mean.mean((-2, -1), keepdim=True)
    return centred, centred.std(0) if centred.dim() == 3 else std


def _assert_same_fits(population, lone, data):
    assert len(population) == len(lone)
    for mine, alone in zip(population, lone, strict=True):
        assert type(mine) is type(alone)
        if hasattr(mine, "losses"):  # a model read back from its cache has none
            np.testing.assert_allclose(mine.losses, alone.losses, atol=ATOL, rtol=0)
        for got, want in zip(_predictions(mine, data), _predictions(alone, data), strict=True):
            torch.testing.assert_close(got, want, atol=ATOL, rtol=0)


CONFIGS = {
    "bradley-terry transformer": BradleyTerryConfig(network=TINY_TF, **STEPS),
    "bradley-terry mlp": BradleyTerryConfig(network=TINY_MLP, **STEPS),
    "ensemble": EnsembleConfig(member=BradleyTerryConfig(network=TINY_TF, **STEPS), num_members=3, std_coefficient=1),
    "distributional crps, beta prior": DistributionalConfig(
        network=TINY_TF,
        beta_prior=BetaPriorConfig(network=TINY_TF, **STEPS),
        **STEPS,
        loss="crps",
        refine_every=10,
        target_samples=3,
    ),
    "distributional energy, uniform": DistributionalConfig(
        network=TINY_TF, prior="uniform", **STEPS, loss="energy", refine_every=10, target_samples=3
    ),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_population_fit_equals_each_lone_fit(name, data):
    config = CONFIGS[name]
    lone = [fit_reward_model(data, config, seed) for seed in SEEDS]
    _assert_same_fits(fit_reward_population(data, config, SEEDS), lone, data)


def test_a_seed_fits_the_same_in_any_population(data):
    config = CONFIGS["distributional crps, beta prior"]
    pair = fit_reward_population(data, config, [3, 11])
    trio = fit_reward_population(data, config, SEEDS)
    _assert_same_fits(pair, trio[1:], data)
    assert not np.allclose(trio[0].losses, trio[1].losses)  # distinct seeds fit distinct models


def test_beta_prior_population_equals_lone_priors(data):
    config = BetaPriorConfig(network=TINY_TF, **STEPS)
    items = map_items(data, "segment")
    lone = [prior_concentrations(fit_beta_prior(data, config, seed, items), data) for seed in SEEDS]
    population = [prior_concentrations(m, data) for m in fit_beta_prior_population(data, config, SEEDS, items)]
    for got, want in zip(population, lone, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-4)


def test_dropout_networks_are_fitted_seed_by_seed_exactly(data):
    config = BradleyTerryConfig(network=TransformerConfig(**{**TINY_TF.__dict__, "dropout": 0.1}), **STEPS)
    lone = [fit_reward_model(data, config, seed) for seed in SEEDS]
    for mine, alone in zip(fit_reward_population(data, config, SEEDS), lone, strict=True):
        assert mine.losses == alone.losses


def test_fit_rewards_fits_the_uncached_seeds_as_one_population_and_caches_each(data, tmp_path, monkeypatch):
    from drlhf_algos import pipeline
    from drlhf_algos.reward import save_model

    config = CONFIGS["bradley-terry mlp"]
    caches = [tmp_path / f"seed{seed}.pt" for seed in SEEDS]
    save_model(fit_reward_model(data, config, SEEDS[1]), caches[1])
    fitted = []
    real = pipeline.fit_reward_population
    monkeypatch.setattr(
        pipeline, "fit_reward_population", lambda d, c, seeds: fitted.append(seeds) or real(d, c, seeds)
    )
    watches = [pipeline.Stopwatch() for _ in SEEDS]
    models = pipeline.fit_rewards(data, config, SEEDS, caches, watches)
    assert fitted == [[SEEDS[0], SEEDS[2]]]  # the cached seed is read, the other two fitted together
    assert all(c.exists() for c in caches) and all(w.seconds["fit_reward"] > 0 for w in watches)
    _assert_same_fits(models, [fit_reward_model(data, config, seed) for seed in SEEDS], data)
