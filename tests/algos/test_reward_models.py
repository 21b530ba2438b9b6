"""Reward models and losses: closed forms, batched ensemble, causality, save/load, seeding, relabelling."""

import numpy as np
import pytest
import torch
from torch.distributions import Beta, kl_divergence

from drlhf_algos.preferences import gather_windows
from drlhf_algos.preferences.synthetic import synthetic_preferences
from drlhf_algos.reward import (
    BetaPriorConfig,
    BradleyTerryConfig,
    DistributionalConfig,
    EnsembleConfig,
    MLPConfig,
    TransformerConfig,
    fit_beta_prior,
    fit_bradley_terry,
    fit_distributional,
    fit_ensemble,
    load_model,
    relabel,
    save_model,
)
from drlhf_algos.reward.beta_prior import beta_elbo, beta_kl
from drlhf_algos.reward.bradley_terry import bradley_terry_loss
from drlhf_algos.reward.distributional import energy_score
from drlhf_algos.reward.networks import build_network
from drlhf_algos.reward.relabel import window_layout

torch.set_num_threads(1)
TINY_TF = TransformerConfig(d_model=16, num_heads=2, num_layers=1, feedforward_dim=32, dropout=0.0, max_length=16)
TINY_MLP = MLPConfig(hidden_dim=16, num_layers=2)


@pytest.fixture(scope="module")
def data():
    return synthetic_preferences(num_episodes=12, episode_length=11, segment_length=4, num_pairs=60, seed=5)


def test_beta_kl_equals_torch_kl_divergence():
    g = torch.Generator().manual_seed(0)
    a, b, a0, b0 = (torch.rand(50, generator=g, dtype=torch.float64) * 10 + 0.05 for _ in range(4))
    torch.testing.assert_close(beta_kl(a, b, a0, b0), kl_divergence(Beta(a, b), Beta(a0, b0)))


def test_beta_elbo_monte_carlo_matches_closed_form_and_is_reparameterised():
    alpha = torch.tensor([0.7, 3.0, 12.0], requires_grad=True)
    beta = torch.tensor([2.0, 3.0, 0.9], requires_grad=True)
    wins, losses = torch.tensor([1.0, 0.5, 2.0]), torch.tensor([0.0, 1.5, 1.0])
    exact = beta_elbo(alpha, beta, wins, losses, 1.0, 1.0, 1.0, num_samples=0)
    torch.manual_seed(0)
    sampled = beta_elbo(alpha, beta, wins, losses, 1.0, 1.0, 1.0, num_samples=200_000)
    torch.testing.assert_close(sampled, exact, atol=2e-2, rtol=0)
    sampled.sum().backward()
    assert alpha.grad is not None and torch.all(alpha.grad != 0)


def test_elbo_maximiser_is_the_conjugate_posterior():
    # with one KL per segment, the best Beta is Beta(alpha0 + wins, beta0 + losses)
    wins, losses, alpha0, beta0 = torch.tensor(3.5), torch.tensor(1.5), 2.0, 0.5
    best = (
        torch.tensor(alpha0 + 3.5, dtype=torch.float64, requires_grad=True),
        torch.tensor(beta0 + 1.5, dtype=torch.float64, requires_grad=True),
    )
    value = beta_elbo(*best, wins, losses, 1.0, alpha0, beta0)
    grads = torch.autograd.grad(value, best)
    assert max(abs(float(g)) for g in grads) < 1e-10
    for da, db in ((0.3, 0.0), (-0.3, 0.2), (0.0, -0.4)):
        other = beta_elbo(best[0].detach() + da, best[1].detach() + db, wins, losses, 1.0, alpha0, beta0)
        assert other < value


def test_bradley_terry_loss_closed_form():
    r1, r2, y = torch.tensor([2.0, -1.0, 0.0]), torch.tensor([0.0, 1.0, 0.0]), torch.tensor([1.0, 0.25, 0.5])
    d = r1 - r2
    expected = -(y * torch.log(torch.sigmoid(d)) + (1 - y) * torch.log(torch.sigmoid(-d))).mean()
    torch.testing.assert_close(bradley_terry_loss(r1, r2, y), expected)


def test_energy_score_is_minimised_by_the_target_spread():
    g = torch.Generator().manual_seed(1)
    targets = torch.randn(4000, 1, generator=g)
    scores = {s: float(energy_score(s * torch.randn(4000, 1, generator=g), targets)) for s in (0.3, 1.0, 3.0)}
    assert scores[1.0] < scores[0.3] and scores[1.0] < scores[3.0]


@pytest.mark.parametrize("network", [TINY_TF, TINY_MLP, TransformerConfig(32, 4, 2, 16, 0.0, 8)])
def test_ensemble_is_one_batched_computation_equal_to_each_member(data, network):
    model = fit_ensemble(data, EnsembleConfig(BradleyTerryConfig(network=network, steps=3), num_members=3), seed=0)
    seg = gather_windows(data, np.array([0, 1, 2]), np.array([0, 3, 5]), 4)
    with torch.no_grad():
        batched = model.member_rewards(seg.observations, seg.actions)
    for e in range(3):
        member = build_network(network, data.obs_dim, data.act_dim, 1)
        member.load_state_dict({k.replace("__", "."): v[e] for k, v in model.stacked.items()})
        member.eval()
        with torch.no_grad():  # also exercises nn.TransformerEncoder's fused inference path in the reference
            torch.testing.assert_close(batched[e], member(seg.observations, seg.actions).squeeze(-1))
    mean, std = model.predict(seg.observations, seg.actions)
    torch.testing.assert_close(mean, batched.mean(0))
    torch.testing.assert_close(std, batched.std(0))


def test_transformer_is_causal():
    net = build_network(TINY_TF, 3, 1, 2).eval()
    obs, act = torch.randn(2, 8, 3), torch.randn(2, 8, 1)
    changed = obs.clone()
    changed[:, 5:] += 10.0
    with torch.no_grad():
        a, b = net(obs, act), net(changed, act)
    torch.testing.assert_close(a[:, :5], b[:, :5])
    assert not torch.allclose(a[:, 5:], b[:, 5:])


def _fitted_models(data):
    quick_prior = BetaPriorConfig(network=TINY_TF, steps=3, batch_size=8)
    return {
        "bt_mlp": fit_bradley_terry(data, BradleyTerryConfig(network=TINY_MLP, steps=3), seed=0),
        "bt_transformer": fit_bradley_terry(data, BradleyTerryConfig(network=TINY_TF, steps=3), seed=0),
        "ensemble": fit_ensemble(data, EnsembleConfig(BradleyTerryConfig(network=TINY_MLP, steps=3), 5, -1.0), 0),
        "beta_prior": fit_beta_prior(data, quick_prior, seed=0),
        "distributional": fit_distributional(
            data,
            DistributionalConfig(
                network=TINY_TF, beta_prior=quick_prior, steps=4, refine_every=2, target_samples=2, batch_size=8
            ),
            seed=0,
        ),
    }


def test_save_load_round_trip_gives_identical_predictions(data, tmp_path):
    seg = gather_windows(data, np.array([0, 4]), np.array([0, 7]), 4)
    for name, model in _fitted_models(data).items():
        save_model(model, tmp_path / f"{name}.pt")
        loaded = load_model(tmp_path / f"{name}.pt")
        assert type(loaded) is type(model) and loaded.config == model.config
        with torch.no_grad():
            if name == "beta_prior":
                ours, theirs = model.concentrations(*seg), loaded.concentrations(*seg)
            else:
                ours, theirs = (
                    model.predict(seg.observations, seg.actions),
                    loaded.predict(seg.observations, seg.actions),
                )
        for a, b in zip(ours, theirs, strict=True):
            assert torch.equal(a, b), name


def test_training_is_seeded_and_reproducible(data):
    def params(model):
        return torch.cat([p.detach().reshape(-1) for p in model.state_dict().values()])

    cfg = DistributionalConfig(
        network=TINY_TF, prior="uniform", steps=6, refine_every=3, target_samples=2, batch_size=8
    )
    for fit, config in ((fit_bradley_terry, BradleyTerryConfig(network=TINY_TF, steps=5)), (fit_distributional, cfg)):
        a, b, c = fit(data, config, seed=1), fit(data, config, seed=1), fit(data, config, seed=2)
        assert torch.equal(params(a), params(b))
        assert not torch.equal(params(a), params(c))


@pytest.mark.parametrize(("length", "stride"), [(4, 4), (4, 1), (4, 3), (1, 1)])
def test_window_layout_scores_every_step_once(length, stride):
    lengths = np.array([1, 3, 4, 5, 11])
    episodes, starts, keep_from = window_layout(lengths, length, stride)
    hits = np.zeros(lengths.sum(), dtype=int)
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    for e, s, k in zip(episodes, starts, keep_from, strict=True):
        for p in range(k, length):
            if s + p < lengths[e]:
                hits[offsets[e] + s + p] += 1
    assert np.all(hits == 1)
    # every window is a segment the query sampler can draw: start in 0 .. L - T (0 for an episode shorter than T)
    np.testing.assert_array_less(-1, starts)
    np.testing.assert_array_less(starts, np.maximum(lengths[episodes] - length, 0) + 1)
    first = np.r_[True, episodes[1:] != episodes[:-1]]
    assert np.all(keep_from[first] == 0)
    assert np.all((keep_from[~first] >= length - stride) & (keep_from[~first] < length))


def test_relabel_scores_an_episode_end_from_a_window_that_ends_there(data):
    """Length-11 episodes, T = 4: the last window starts at 7 (steps 7..10), not at 8 with a padded step the model
    never saw in training; steps 8..10 are its positions 1..3 and step 7 keeps the previous window's score."""
    model = _fitted_models(data)["distributional"]
    labels = relabel(model, data)
    with torch.no_grad():
        seg = gather_windows(data, np.array([2, 2]), np.array([7, 4]), 4)
        mean, _ = model.predict(seg.observations, seg.actions)
    np.testing.assert_allclose(labels.mean[2 * 11 + 8 : 2 * 11 + 11], mean[0, 1:].numpy(), atol=1e-6)
    assert labels.mean[2 * 11 + 7] == pytest.approx(float(mean[1, 3]), abs=1e-6)


def test_relabel_matches_direct_predictions_in_flat_order(data):
    models = _fitted_models(data)
    mlp = relabel(models["bt_mlp"], data)
    with torch.no_grad():
        obs = torch.from_numpy(data.observations)[None]
        act = torch.from_numpy(data.actions)[None]
        np.testing.assert_allclose(mlp.mean, models["bt_mlp"].predict(obs, act)[0][0].numpy(), rtol=1e-5, atol=1e-6)
    model = models["distributional"]
    chunks, full = relabel(model, data), relabel(model, data, stride=1)
    assert chunks.mean.shape == (data.num_transitions,) and np.all(chunks.std > 0)
    episode, t = 3, 6  # flat index 3 * 11 + 6: chunked context = steps 4..6, full context = steps 3..6
    with torch.no_grad():
        seg = gather_windows(data, np.array([episode, episode]), np.array([4, 3]), 4)
        mean, std = model.predict(seg.observations, seg.actions)
    assert chunks.mean[episode * 11 + t] == pytest.approx(float(mean[0, 2]), abs=1e-6)
    assert full.mean[episode * 11 + t] == pytest.approx(float(mean[1, 3]), abs=1e-6)
    assert full.std[episode * 11 + t] == pytest.approx(float(std[1, 3]), abs=1e-6)
    draws = chunks.sample(np.random.default_rng(0), 3)
    assert draws.shape == (3, data.num_transitions)


def test_fit_reward_model_picks_the_learner_by_config_type():
    from drlhf_algos.reward import EnsembleConfig, fit_reward_model
    from drlhf_algos.reward.ensemble import EnsembleRewardModel
    from drlhf_algos.reward.models import PointRewardModel

    data = synthetic_preferences(num_episodes=6, episode_length=4, segment_length=2, num_pairs=12, seed=0)
    member = BradleyTerryConfig(network=MLPConfig(8, 1), steps=2)
    assert isinstance(fit_reward_model(data, member), PointRewardModel)
    assert isinstance(fit_reward_model(data, EnsembleConfig(member=member, num_members=2)), EnsembleRewardModel)
    with pytest.raises(TypeError, match="config: expected BradleyTerryConfig"):
        fit_reward_model(data, MLPConfig())
