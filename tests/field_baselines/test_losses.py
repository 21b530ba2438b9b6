"""IQL's and CPL's losses against closed forms that a change of reduction (mean / sum), of which weight multiplies
which term, or of what is detached would break (references: ikostrikov/implicit_q_learning, jhejna/cpl)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from field_baselines.cpl import CPLConfig, biased_bce, cpl_loss, pair_segments, segment_scores
from field_baselines.iql import IQL, IQLConfig, actor_loss, advantage_weights, critic_loss, expectile_loss


def softplus(x: float) -> float:
    return math.log1p(math.exp(x))


def test_expectile_weights_tau_where_q_exceeds_v_and_averages():
    diff = torch.tensor([1.0, -2.0])  # q - v
    assert float(expectile_loss(diff, 0.7)) == pytest.approx((0.7 * 1 + 0.3 * 4) / 2)  # not the sum 1.9, not 1.55
    assert float(expectile_loss(diff, 0.5)) == pytest.approx(0.5 * (1 + 4) / 2)  # tau 0.5: half the MSE


def test_critic_loss_sums_the_two_critics_and_averages_the_batch():
    q1, q2, y = torch.tensor([1.0, 2.0]), torch.tensor([0.0, 1.0]), torch.tensor([0.0, 0.0])
    assert float(critic_loss(q1, q2, y)) == pytest.approx(((1 + 0) + (4 + 1)) / 2)


def test_advantage_weights_are_exp_beta_adv_clipped_at_100_and_detached():
    q = torch.tensor([0.0, 1.0, 10.0], requires_grad=True)
    v = torch.zeros(3, requires_grad=True)
    w = advantage_weights(q, v, temperature=3.0)
    assert w.tolist() == pytest.approx([1.0, math.exp(3.0), 100.0])
    assert not w.requires_grad
    log_probs = torch.tensor([-1.0, -2.0, -0.5], requires_grad=True)
    loss = actor_loss(log_probs, w)
    assert float(loss.detach()) == pytest.approx(-(1 * -1 + math.exp(3) * -2 + 100 * -0.5) / 3)
    loss.backward()
    assert log_probs.grad.tolist() == pytest.approx((-w / 3).tolist())


def test_one_update_moves_the_critics_and_the_target_by_target_tau_of_them():
    torch.manual_seed(0)
    learner = IQL(2, IQLConfig(hidden=(8,), lr=1e-2), num_actions=2)
    obs, actions = torch.randn(16, 2), torch.randint(0, 2, (16,))
    target_before = [p.clone() for p in learner.target.parameters()]
    critics_before = [p.clone() for p in learner.critics.parameters()]
    learner.update(obs, actions, torch.ones(16), obs, torch.zeros(16))
    pairs = zip(target_before, critics_before, learner.target.parameters(), learner.critics.parameters(), strict=True)
    for tb, cb, tp, cp in pairs:
        assert torch.allclose(tp, 0.995 * tb + 0.005 * cp, atol=1e-6)
        assert not torch.allclose(cp, cb)


def test_cpl_score_is_alpha_times_the_masked_sum_of_log_probs():
    lp = torch.tensor([[-1.0, -2.0, -3.0]])
    mask = torch.tensor([[1.0, 1.0, 0.0]])
    assert float(segment_scores(lp, mask, alpha=0.1)) == pytest.approx(-0.3)  # a sum (a mean would be -0.15)


def test_cpl_biased_bce_puts_the_bias_on_the_dispreferred_score():
    s1, s2 = torch.tensor([2.0, 2.0]), torch.tensor([-1.0, -1.0])
    label = torch.tensor([1.0, 0.0])  # first pair: segment 1 preferred; second: segment 2
    expected = (softplus(-(2.0 - 0.5 * -1.0)) + softplus(-(-1.0 - 0.5 * 2.0))) / 2
    assert float(biased_bce(s1, s2, label, bias=0.5)) == pytest.approx(expected)
    plain = (softplus(-3.0) + softplus(3.0)) / 2  # bias 1: the Bradley-Terry cross-entropy on s1 - s2
    assert float(biased_bce(s1, s2, label, bias=1.0)) == pytest.approx(plain)


def test_cpl_loss_adds_bc_coeff_times_the_mean_step_nll():
    lp = torch.tensor([[[-1.0, -2.0], [-3.0, -4.0]]])  # (B=1, 2, T=2)
    mask = torch.tensor([[[1.0, 1.0], [1.0, 0.0]]])
    config = CPLConfig(alpha=0.5, contrastive_bias=0.75, bc_coeff=2.0)
    out = cpl_loss(lp, mask, torch.tensor([1.0]), config)
    s1, s2 = 0.5 * -3.0, 0.5 * -3.0
    assert float(out["cpl_loss"]) == pytest.approx(softplus(-(s1 - 0.75 * s2)))
    assert float(out["bc_loss"]) == pytest.approx((1 + 2 + 3) / 3)  # mean over the three valid steps
    assert float(out["loss"]) == pytest.approx(float(out["cpl_loss"]) + 2.0 * 2.0)


def test_pair_segments_mask_the_steps_past_an_episode_end():
    data = SimpleNamespace(
        segment_length=3,
        pair_starts=np.array([[0, 1]]),
        pair_episodes=np.array([[0, 1]]),
        episode_lengths=np.array([2, 4]),
        episode_offsets=np.array([0, 2]),
        observations=np.arange(6, dtype=np.float32)[:, None],
        next_observations=lambda: np.arange(1, 7, dtype=np.float32)[:, None],
        terminations=np.array([False, True, False, False, False, True]),
        actions=np.arange(6),
        num_actions=6,
        labels=np.array([1.0]),
    )
    seg = pair_segments(data)
    assert seg["mask"].tolist() == [[[1, 1, 0], [1, 1, 1]]]
    assert seg["actions"][0, 1].tolist() == [3, 4, 5] and seg["actions"][0, 0, :2].tolist() == [0, 1]
    assert seg["obs"].shape == (1, 2, 3, 1)
    assert seg["next_obs"][0, 1, :, 0].tolist() == [4.0, 5.0, 6.0] and seg["terminated"][0, 1].tolist() == [0, 0, 1]


def test_accuracy_counts_strict_labels_only_and_is_none_without_them():
    from field_baselines.cpl import preference_accuracy
    from field_baselines.policy import Policy

    policy = Policy(1, (4,), num_actions=2)
    torch.nn.init.zeros_(policy.net[-1].weight)
    with torch.no_grad():
        policy.net[-1].bias.copy_(torch.tensor([2.0, 0.0]))  # action 0 is the likelier one everywhere
    actions = torch.tensor([[[0, 0], [1, 1]], [[1, 1], [0, 0]], [[0, 1], [1, 0]]])  # (3 pairs, 2, T=2)
    segments = {"obs": torch.zeros(3, 2, 2, 1), "actions": actions, "mask": torch.ones(3, 2, 2)}
    accuracy = preference_accuracy(policy, {**segments, "label": torch.tensor([1.0, 1.0, 0.5])}, alpha=0.1)
    assert accuracy == 0.5  # the tie is left out; pair 0 ranked right, pair 1 wrong
    assert preference_accuracy(policy, {**segments, "label": torch.full((3,), 0.5)}, alpha=0.1) is None


def _learner_with_constant_critics() -> IQL:
    """A small discrete IQL whose target critics output 5 and online critics 0 everywhere."""
    learner = IQL(3, IQLConfig(hidden=(8,), lr=1e-2), num_actions=2)
    for critic in learner.critics:
        torch.nn.init.zeros_(critic.net[-1].weight)
        torch.nn.init.zeros_(critic.net[-1].bias)
    for target in learner.target:
        torch.nn.init.zeros_(target.net[-1].weight)
        torch.nn.init.constant_(target.net[-1].bias, 5.0)  # target Q = 5, online Q = 0 everywhere
    return learner


def test_update_order_and_inputs_are_the_references():
    """Value on the *target* critic, actor weights from the target critic and the *new* value, critics regressed on
    ``r + gamma (1 - done) V_new(s')``: each returned loss is recomputed here from those inputs."""
    torch.manual_seed(0)
    learner = _learner_with_constant_critics()
    obs, next_obs = torch.randn(8, 3), torch.randn(8, 3)
    actions, rewards = torch.randint(0, 2, (8,)), torch.rand(8)
    done = torch.tensor([0.0, 1.0] * 4)
    with torch.no_grad():
        v_before = learner.value(obs)[:, 0]
        log_probs = learner.policy.log_prob(obs, actions)
    losses = learner.update(obs, actions, rewards, next_obs, done)
    with torch.no_grad():
        v_new, v_new_next = learner.value(obs)[:, 0], learner.value(next_obs)[:, 0]
    assert losses["value_loss"] == pytest.approx(float(expectile_loss(5.0 - v_before, 0.7)), rel=1e-5)
    weights = torch.exp(3.0 * (5.0 - v_new)).clamp(max=100.0)
    assert losses["actor_loss"] == pytest.approx(float(-(weights * log_probs).mean()), rel=1e-5)
    target = rewards + 0.99 * (1.0 - done) * v_new_next
    assert losses["critic_loss"] == pytest.approx(float((2 * target.pow(2)).mean()), rel=1e-5)


def test_ipl_implicit_reward_discounts_a_clamped_detached_next_value():
    from field_baselines.ipl import IPLConfig, implicit_rewards

    config = IPLConfig(chi2_coeff=0.5, discount=0.99)  # clamp at 1 / (0.5 * 0.01) = 200
    q = torch.tensor([1.0, 2.0, 0.0], requires_grad=True)
    next_v = torch.tensor([3.0, 7.0, 1000.0], requires_grad=True)
    r = implicit_rewards(q, next_v, torch.tensor([0.0, 1.0, 0.0]), config)
    assert r.tolist() == pytest.approx([1.0 - 0.99 * 3.0, 2.0, -0.99 * 200.0])
    r.sum().backward()
    assert next_v.grad is None and q.grad.tolist() == [1.0, 1.0, 1.0]


def test_ipl_critic_loss_is_bce_on_segment_sums_plus_chi2_on_every_valid_step():
    from field_baselines.ipl import ipl_critic_loss

    rewards = torch.tensor([[[[1.0, 2.0], [0.5, 9.0]]], [[[0.0, 0.0], [1.0, 9.0]]]])  # (E=2, B=1, 2, T=2)
    mask = torch.tensor([[[1.0, 1.0], [1.0, 0.0]]])
    out = ipl_critic_loss(rewards, mask, torch.tensor([1.0]), chi2_coeff=0.5)
    # critic 0: sums 3 and 0.5; critic 1: sums 0 and 1; the padded 9s count nowhere
    assert float(out["preference_loss"]) == pytest.approx((softplus(-2.5) + softplus(1.0)) / 2)
    assert float(out["chi2_loss"]) == pytest.approx(0.5 * ((1 + 4 + 0.25) + (0 + 0 + 1)) / 6)
    assert float(out["loss"]) == pytest.approx(float(out["preference_loss"] + out["chi2_loss"]))


def test_ipl_update_reads_the_target_critic_and_the_new_value_as_the_reference():
    from field_baselines.ipl import IPLConfig, ipl_critic_loss, ipl_update

    torch.manual_seed(0)
    config = IPLConfig(hidden=(8,), lr=1e-2)
    learner = _learner_with_constant_critics()
    batch = {
        "obs": torch.randn(4, 2, 3, 3),
        "next_obs": torch.randn(4, 2, 3, 3),
        "actions": torch.randint(0, 2, (4, 2, 3)),
        "terminated": torch.zeros(4, 2, 3),
        "mask": torch.ones(4, 2, 3),
        "label": torch.tensor([1.0, 0.0, 0.5, 1.0]),
    }
    with torch.no_grad():
        v_before = learner.value(batch["obs"])[..., 0]
    losses = ipl_update(learner, batch, config)
    with torch.no_grad():
        v_new_next = learner.value(batch["next_obs"])[..., 0]
    assert losses["value_loss"] == pytest.approx(float(expectile_loss(5.0 - v_before.flatten(), 0.7)), rel=1e-5)
    rewards = (-0.99 * v_new_next).expand(2, -1, -1, -1)  # Q = 0: the reward is -gamma V_new(s')
    expected = ipl_critic_loss(rewards, batch["mask"], batch["label"], 0.5)
    assert losses["preference_loss"] == pytest.approx(float(expected["preference_loss"]), rel=1e-5)
    assert losses["chi2_loss"] == pytest.approx(float(expected["chi2_loss"]), rel=1e-5)


def test_continuous_policy_keeps_its_mean_in_the_action_box_and_scores_gaussian_log_probs():
    from field_baselines.policy import Policy

    policy = Policy(2, (8,), action_low=[-2.0, 0.0], action_high=[2.0, 1.0])
    torch.nn.init.zeros_(policy.net[-1].weight)
    torch.nn.init.zeros_(policy.net[-1].bias)
    action, _ = policy.predict(np.zeros(2, dtype=np.float32))
    assert action.tolist() == pytest.approx([0.0, 0.5])  # tanh(0): the box's centre
    with torch.no_grad():
        policy.net[-1].bias.fill_(50.0)
    assert np.allclose(policy.predict(np.zeros((3, 2), dtype=np.float32))[0], [[2.0, 1.0]] * 3)
    with torch.no_grad():
        policy.net[-1].bias.zero_()
    log_prob = policy.log_prob(torch.zeros(1, 2), torch.tensor([[1.0, 0.5]]))
    std = torch.tensor([2.0, 0.5])  # exp(log_std = 0) times the half widths
    expected = torch.distributions.Normal(torch.tensor([0.0, 0.5]), std).log_prob(torch.tensor([1.0, 0.5])).sum()
    assert float(log_prob.detach()) == pytest.approx(float(expected))


def test_iql_trains_on_continuous_actions():
    from types import SimpleNamespace

    from field_baselines.iql import train_iql

    rng = np.random.default_rng(0)
    transitions = {
        "obs": rng.normal(size=(64, 3)),
        "actions": rng.uniform(-1, 1, size=(64, 2)),
        "rewards": rng.normal(size=64),
        "next_obs": rng.normal(size=(64, 3)),
        "terminated": np.zeros(64),
    }
    space = SimpleNamespace(low=-np.ones(2, np.float32), high=np.ones(2, np.float32))
    learner = train_iql(transitions, IQLConfig(hidden=(8,), n_updates=5, batch_size=16), 0, None, space)
    assert set(learner.last_losses) == {"value_loss", "actor_loss", "critic_loss"}
    assert all(np.isfinite(v) for v in learner.last_losses.values())
    assert learner.policy.predict(np.zeros(3, np.float32))[0].shape == (2,)
