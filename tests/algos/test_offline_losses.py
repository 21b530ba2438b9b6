"""Closed forms of the offline losses and risk functions, and the batched ensembles against per-member loops."""

import math

import pytest
import torch
import torch.nn.functional as F

from drlhf_algos.offline.losses import (
    conservative_penalty,
    cvar_fractions,
    cvar_of_quantiles,
    next_threshold,
    quantile_huber_loss,
    rockafellar_uryasev,
    static_cvar_score,
)
from drlhf_algos.offline.multipliers import LagrangeMultiplier
from drlhf_algos.offline.networks import EnsembleLayerNorm, EnsembleLinear, EnsembleMLP, QuantileEnsemble


def test_quantile_huber_loss_single_pairs():
    # u = 2 > 0: weight tau = 0.3, huber(2) = 2 - 0.5 = 1.5 (kappa 1) -> 0.45
    assert quantile_huber_loss(torch.tensor([[0.0]]), torch.tensor([[2.0]]), torch.tensor([[0.3]])).item() == (
        pytest.approx(0.45)
    )
    # u = -0.5 < 0: weight 1 - tau = 0.7, huber = 0.5 * 0.25 = 0.125 -> 0.0875
    assert quantile_huber_loss(torch.tensor([[1.0]]), torch.tensor([[0.5]]), torch.tensor([[0.3]])).item() == (
        pytest.approx(0.0875)
    )
    # kappa = 2 and |u| = 3: huber = 2 * (3 - 1) = 4, divided by kappa -> 2, weight 0.3 -> 0.6
    loss = quantile_huber_loss(torch.tensor([[0.0]]), torch.tensor([[3.0]]), torch.tensor([[0.3]]), kappa=2.0)
    assert loss.item() == pytest.approx(0.6)


def test_quantile_huber_loss_averages_over_fractions_and_targets():
    pred, taus = torch.tensor([[0.0, 1.0]]), torch.tensor([[0.25, 0.75]])
    target = torch.tensor([[0.5, 3.0]])
    u = target.view(1, 1, 2) - pred.view(1, 2, 1)
    huber = F.huber_loss(u, torch.zeros_like(u), reduction="none")
    expected = (torch.abs(taus.view(1, 2, 1) - (u < 0).float()) * huber).mean()
    assert quantile_huber_loss(pred, target, taus).item() == pytest.approx(expected.item())


def test_quantile_huber_loss_of_n_identical_fractions_equals_the_one_fraction_loss():
    # Eq. 12 and CODAC average over the predicted fractions: repeating one fraction N times must not scale the loss
    # by N (a sum over fractions would make the conservative weight effectively cql_weight / N).
    torch.manual_seed(0)
    pred, target, tau = torch.randn(5, 1), torch.randn(5, 7), torch.rand(5, 1)
    one = quantile_huber_loss(pred, target, tau)
    for n in (2, 16, 32):
        assert quantile_huber_loss(pred.expand(5, n), target, tau.expand(5, n)).item() == pytest.approx(one.item())


def test_quantile_huber_minimiser_is_the_tau_quantile():
    targets = torch.arange(100.0).view(1, 100)  # 0..99
    candidates = torch.linspace(0, 99, 991)
    losses = [quantile_huber_loss(c.view(1, 1), targets, torch.tensor([[0.25]]), kappa=1e-3).item() for c in candidates]
    best = candidates[int(torch.tensor(losses).argmin())].item()
    assert 24.0 <= best <= 25.0  # any point between the 25th and 26th order statistics


def test_cvar_of_a_known_quantile_vector():
    quantiles = torch.tensor([5.0, 1.0, 3.0, 2.0, 4.0, 6.0, 8.0, 7.0, 10.0, 9.0])  # unsorted 1..10
    assert cvar_of_quantiles(quantiles, 0.1).item() == pytest.approx(1.0)
    assert cvar_of_quantiles(quantiles, 0.25).item() == pytest.approx((1 + 2 + 0.5 * 3) / 2.5)
    assert cvar_of_quantiles(quantiles, 1.0).item() == pytest.approx(5.5)
    with pytest.raises(ValueError, match="alpha"):
        cvar_of_quantiles(quantiles, 0.0)


def test_cvar_fractions_give_unbiased_cvar():
    torch.manual_seed(0)
    # Z ~ U(0, 1): quantile function is the identity, CVaR_0.2 = 0.1
    assert cvar_fractions((200_000,), 0.2).mean().item() == pytest.approx(0.1, abs=1e-3)


def test_rockafellar_uryasev_maximum_is_cvar_at_the_alpha_quantile():
    quantiles = torch.arange(1.0, 11.0)  # uniform over 1..10
    grid = torch.linspace(0, 11, 1101)
    ru = rockafellar_uryasev(quantiles.expand(len(grid), -1), grid, alpha=0.2)
    assert ru.max().item() == pytest.approx(cvar_of_quantiles(quantiles, 0.2).item())  # (1 + 2) / 2
    assert 2.0 - 1e-6 <= grid[ru.argmax()].item() <= 3.0 + 1e-6  # alpha N = 2: any q in [Z_(2), Z_(3)]
    assert static_cvar_score(quantiles, torch.tensor(0.5)).item() == 0.0  # q below every outcome
    assert static_cvar_score(quantiles, torch.tensor(3.0)).item() == pytest.approx(-(2 + 1) / 10)


def test_threshold_update_tracks_the_remaining_return():
    gamma, rewards = 0.9, [-1.0, -2.0, 0.5]
    q0 = torch.tensor(-4.0)
    q = q0
    for r in rewards:
        q = next_threshold(q, torch.tensor(r), gamma)
    discounted = sum(gamma**t * r for t, r in enumerate(rewards))
    assert q.item() == pytest.approx((q0.item() - discounted) / gamma**3)
    assert next_threshold(torch.tensor(-4.0951), torch.tensor(-1.0), 0.9).item() == pytest.approx(-3.439, abs=1e-5)


def test_conservative_penalty_is_logsumexp_minus_data_value():
    ood, data = torch.tensor([[0.0, math.log(3.0)]]), torch.tensor([1.0])
    assert conservative_penalty(ood, data).item() == pytest.approx(math.log(4.0) - 1.0)
    assert conservative_penalty(ood, data, temperature=2.0).item() == pytest.approx(
        2 * math.log(1 + math.sqrt(3)) - 1.0
    )


def test_lagrange_multiplier_is_bounded_and_comes_back_down():
    multiplier = LagrangeMultiplier(threshold=0.0, lr=0.5, maximum=5.0)
    for _ in range(200):
        multiplier.update(torch.tensor(100.0))  # penalty far above the threshold: push up
    assert multiplier.value.item() == pytest.approx(5.0)
    for _ in range(20):
        multiplier.update(torch.tensor(-100.0))
    assert multiplier.value.item() < 1.0


def test_ensemble_mlp_equals_a_loop_over_members():
    torch.manual_seed(0)
    net = EnsembleMLP(3, 4, 2, (8, 8), layer_norm=True)
    x = torch.randn(5, 4)
    out = net(x)
    for m in range(3):
        h = x
        for layer in net.net:
            if isinstance(layer, EnsembleLinear):
                h = h @ layer.weight[m] + layer.bias[m]
            elif isinstance(layer, EnsembleLayerNorm):
                h = F.layer_norm(h, h.shape[-1:]) * layer.weight[m] + layer.bias[m]
            else:
                h = layer(h)
        assert torch.allclose(out[m], h, atol=1e-5)


def test_quantile_ensemble_members_are_independent_and_fractions_per_row():
    torch.manual_seed(0)
    net = QuantileEnsemble(2, 3, 4, (16, 16))
    x, taus = torch.randn(5, 3), torch.rand(5, 7)
    out = net(x, taus)
    assert out.shape == (2, 5, 7, 4)
    assert torch.allclose(net(x[:2], taus[:2, :3]), out[:, :2, :3], atol=1e-6)  # rows and fractions don't mix
    with torch.no_grad():
        net.head[-1].weight[1].zero_()
        net.head[-1].bias[1].fill_(3.0)
    changed = net(x, taus)
    assert torch.allclose(changed[0], out[0]) and torch.all(changed[1] == 3.0)


def test_bf16_matmuls_stay_close_to_float32_and_return_float32():
    torch.manual_seed(0)
    exact = QuantileEnsemble(2, 6, 3, (64, 64))
    fast = QuantileEnsemble(2, 6, 3, (64, 64), bf16=True)
    fast.load_state_dict(exact.state_dict())
    x, taus = torch.randn(32, 6), torch.rand(32, 8)
    reference, approx = exact(x, taus), fast(x, taus)
    assert approx.dtype == torch.float32 and reference.dtype == torch.float32
    assert not torch.equal(approx, reference)  # bf16 really ran
    assert torch.allclose(approx, reference, atol=0.05 * reference.abs().max().item())
