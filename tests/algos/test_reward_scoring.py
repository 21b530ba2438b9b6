"""The closed-form scoring rules of the distributional reward model: CRPS and NLL against Monte Carlo and
torch.distributions, their reduction (a mean, not a sum), the spread preconditioner, and a fit whose sigma follows
the evidence."""

import math

import numpy as np
import pytest
import torch

from drlhf_algos.reward.distributional import DistributionalConfig, energy_score
from drlhf_algos.reward.scoring import gaussian_crps, gaussian_nll, precondition_spread, return_moments


def _monte_carlo_crps(mean: float, std: float, y: float, n: int = 400_000) -> float:
    """E|X - y| - E|X - X'| / 2 for X ~ N(mean, std^2) by Monte Carlo (the CRPS's kernel form)."""
    rng = np.random.default_rng(0)
    x, x2 = rng.normal(mean, std, n), rng.normal(mean, std, n)
    return float(np.abs(x - y).mean() - 0.5 * np.abs(x - x2).mean())


@pytest.mark.parametrize(("mean", "std", "y"), [(0.0, 1.0, 0.0), (0.3, 0.05, 0.41), (-2.0, 3.0, 4.0)])
def test_gaussian_crps_matches_its_kernel_form_by_monte_carlo(mean, std, y):
    closed = float(gaussian_crps(torch.tensor([mean]), torch.tensor([std]), torch.tensor([[y]])))
    assert closed == pytest.approx(_monte_carlo_crps(mean, std, y), rel=0.01, abs=2e-4 * std)
    if (mean, std, y) == (0.0, 1.0, 0.0):  # 2 phi(0) - 1 / sqrt(pi)
        assert closed == pytest.approx((math.sqrt(2.0) - 1.0) / math.sqrt(math.pi))


def test_gaussian_crps_is_the_integral_of_the_squared_cdf_difference():
    """CRPS(F, y) = int (F(x) - 1[x >= y])^2 dx, with F from torch.distributions.Normal, by quadrature."""
    normal = torch.distributions.Normal(torch.tensor(0.7, dtype=torch.float64), torch.tensor(0.4, dtype=torch.float64))
    x = torch.linspace(-6.0, 8.0, 200_001, dtype=torch.float64)
    y = 1.3
    integrand = (normal.cdf(x) - (x >= y).double()) ** 2
    quadrature = float(torch.trapezoid(integrand, x))
    closed = float(gaussian_crps(normal.mean[None], normal.stddev[None], torch.tensor([[y]], dtype=torch.float64)))
    assert closed == pytest.approx(quadrature, rel=1e-4)


def test_gaussian_nll_is_torch_normal_log_prob_without_its_constant():
    mean, std = torch.tensor([0.2, -1.0]), torch.tensor([0.5, 2.0])
    targets = torch.tensor([[0.1, 3.0], [1.0, -1.5], [0.2, 0.0]])
    log_prob = torch.distributions.Normal(mean, std).log_prob(targets)
    expected = -(log_prob + 0.5 * math.log(2.0 * math.pi)).mean()
    assert float(gaussian_nll(mean, std, targets)) == pytest.approx(float(expected), rel=1e-6)


def test_scores_are_means_over_draws_and_segments():
    """Repeating the batch or the draws N times leaves the loss unchanged: a sum would scale it by N (and the
    learning rate with it)."""
    gen = torch.Generator().manual_seed(0)
    mean, std = torch.randn(5, generator=gen), torch.rand(5, generator=gen) + 0.1
    targets = torch.randn(7, 5, generator=gen)
    for score in (gaussian_crps, gaussian_nll):
        one = float(score(mean, std, targets))
        assert float(score(mean.repeat(4), std.repeat(4), targets.repeat(1, 4))) == pytest.approx(one, rel=1e-6)
        assert float(score(mean, std, targets.repeat(3, 1))) == pytest.approx(one, rel=1e-6)
    # the energy score (paper's variant) estimates the same CRPS: equal in expectation for many model samples
    draws = mean + std * torch.randn(20_000, 5, generator=gen)
    assert float(energy_score(draws, targets)) == pytest.approx(float(gaussian_crps(mean, std, targets)), rel=0.02)


def test_crps_expectation_is_smallest_at_the_targets_spread():
    """Proper: against draws of N(0, 0.3^2) the mean CRPS over a grid of model stds is lowest at 0.3."""
    targets = torch.randn(200_000, 1, generator=torch.Generator().manual_seed(1)) * 0.3
    stds = torch.tensor([0.1, 0.2, 0.25, 0.3, 0.35, 0.4, 0.6])
    scores = [float(gaussian_crps(torch.zeros(1), s[None], targets)) for s in stds]
    assert int(np.argmin(scores)) == 3


def test_return_moments_are_the_discounted_sum_of_independent_gaussians():
    mean = torch.tensor([[1.0, 2.0, 3.0, 9.0]])
    std = torch.tensor([[0.1, 0.2, 0.3, 5.0]])
    mask = torch.tensor([[1.0, 1.0, 1.0, 0.0]])  # the last step is padding
    m, s = return_moments(mean, std, mask, discount=0.5)
    assert float(m) == pytest.approx(1.0 + 1.0 + 0.75)
    assert float(s) == pytest.approx(math.sqrt(0.01 + 0.04 * 0.25 + 0.09 * 0.0625))


def test_precondition_spread_keeps_the_value_and_divides_the_log_gradient_by_the_spread():
    raw = torch.tensor([math.log(0.1), math.log(2.0)], requires_grad=True)
    std = torch.exp(raw)
    out = precondition_spread(std)
    assert torch.allclose(out, std)
    out.sum().backward()
    # d std / d raw = std; preconditioned: std / std = 1
    assert torch.allclose(raw.grad, torch.ones(2))


def test_config_rejects_unknown_losses_and_bad_fields():
    with pytest.raises(ValueError, match="loss"):
        DistributionalConfig(loss="mse")
    with pytest.raises(ValueError, match="sigma_init"):
        DistributionalConfig(sigma_init=0.0)
    with pytest.raises(ValueError, match="item_fraction"):
        DistributionalConfig(item_fraction=1.5)


def test_item_fraction_draws_every_item_alike_however_many_members_it_has():
    from drlhf_algos.reward.distributional import _batch_sampler

    index = np.array([0, 0, 0, 0, 1, 2, 0, 2])  # item 0 has 5 segments, item 1 one, item 2 two
    config = DistributionalConfig(batch_size=3, item_fraction=1.0)
    draw = _batch_sampler((index, 3), index.size, config, np.random.default_rng(0))
    batches = np.stack([draw() for _ in range(3000)])
    assert all(sorted(index[b]) == [0, 1, 2] for b in batches)  # one member of each item per batch
    counts = np.bincount(batches.reshape(-1), minlength=index.size)
    np.testing.assert_allclose(counts[index == 0] / 3000, 1 / 5, atol=0.03)  # members uniformly within an item
    segments = _batch_sampler((index, 3), index.size, DistributionalConfig(batch_size=3), np.random.default_rng(0))
    share = np.mean([np.isin(segments(), np.flatnonzero(index == 0)).mean() for _ in range(3000)])
    assert share == pytest.approx(5 / 8, abs=0.02)  # item_fraction 0: segments uniformly, item 0 by its size
