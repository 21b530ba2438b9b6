"""Config fields for CODAC's reference-code choices (a Polyak-averaged target actor, the actor score's order of
min and mean): what each computes, that a checkpoint carries the target actor, and that runs which do not set them
keep their run keys."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from drlhf_algos.benchmark.execute import resolve_config
from drlhf_algos.config import from_plain, to_plain
from drlhf_algos.offline import CODACConfig, CQLConfig, FixedRewards, OfflineDataset, make_learner, train
from drlhf_algos.offline.config import TrainConfig
from drlhf_algos.pipeline import MethodConfig

SMALL = {"hidden": (8, 8), "n_quantiles": 4, "n_target_quantiles": 4, "n_sampled_actions": 2}


def _learner(config, seed=0):
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((64, 3)).astype(np.float32)
    dataset = OfflineDataset(obs, rng.uniform(-1, 1, (64, 2)), np.roll(obs, -1, 0), rng.random(64) < 0.1)
    rewards = FixedRewards(rng.standard_normal(64))
    return make_learner(config, dataset, rewards, seed=seed), dataset, rewards


def test_added_fields_stay_out_of_the_plain_form_until_set():
    config = CODACConfig(**SMALL)
    assert "target_actor" not in to_plain(config) and "score_order" not in to_plain(config)
    changed = dataclasses.replace(config, target_actor=True, score_order="mean_then_min")
    plain = to_plain(changed)
    assert plain["target_actor"] is True and plain["score_order"] == "mean_then_min"
    assert from_plain(CODACConfig, plain) == changed and from_plain(CODACConfig, to_plain(config)) == config
    default = resolve_config("Oracle-CODAC", "quick", {})[2]
    assert resolve_config("Oracle-CODAC", "quick", {"offline.target_actor": True})[2] != default
    tree = resolve_config("Oracle-CODAC", "quick", {"offline.score_order": "mean_then_min"})[1]
    assert isinstance(tree, MethodConfig) and tree.offline.score_order == "mean_then_min"


def test_mean_then_min_is_each_critics_mean_then_the_min():
    learner, dataset, _ = _learner(CODACConfig(**SMALL, score_order="mean_then_min"))
    torch.manual_seed(0)
    with torch.no_grad():  # critics far apart, so that they cross between fractions
        for p in learner.critic.parameters():
            p.add_(torch.randn_like(p))
    ctx, actions = torch.randn(5, 3), torch.rand(5, 2) * 2 - 1
    torch.manual_seed(1)
    score = learner.actor_score(ctx, actions, None)
    torch.manual_seed(1)
    z = learner.critic(learner.critic_inputs(ctx, actions), torch.rand(5, 4))  # (E, B, N), the same fractions
    torch.testing.assert_close(score, z.mean(-1).amin(0))
    library = z.amin(0).mean(-1)  # the library's order: never above the reference's, and here below it
    assert (score >= library - 1e-6).all() and not torch.allclose(score, library)
    with pytest.raises(ValueError, match="mean_then_min.*not for static_cvar"):
        CODACConfig(objective="static_cvar", score_order="mean_then_min")


def test_the_target_actor_is_a_polyak_average_and_gives_the_td_next_action():
    config = CQLConfig(hidden=(8, 8), n_sampled_actions=2, target_actor=True)
    learner, dataset, rewards = _learner(config)
    assert _learner(CQLConfig(hidden=(8, 8)))[0].target_actor is None
    before = [p.clone() for p in learner.target_actor.parameters()]
    batch = dataset.batch(np.arange(16), rewards(np.arange(16), np.random.default_rng(0)))
    learner.update(batch)
    for old, target, actor in zip(before, learner.target_actor.parameters(), learner.actor.parameters(), strict=True):
        torch.testing.assert_close(target, old + config.tau * (actor - old))
    ctx = learner._contexts(batch)
    torch.manual_seed(2)
    samples = learner._policy_samples(ctx)
    torch.manual_seed(2)  # the same draws in the same order: the current actor's, the uniform ones, the target's
    learner.actor(torch.cat([ctx.now, ctx.next]).repeat_interleave(config.n_sampled_actions, dim=0))
    torch.rand(16, config.n_sampled_actions, 2)
    expected, _ = learner.target_actor(ctx.next)
    torch.testing.assert_close(samples.next_action, expected)


def test_a_checkpoint_carries_the_target_actor(tmp_path):
    config = CQLConfig(hidden=(8, 8), n_sampled_actions=2, target_actor=True)
    learner, dataset, rewards = _learner(config)
    train(learner, dataset, rewards, TrainConfig(n_updates=6, batch_size=16, checkpoint_every=3), 0, run_dir=tmp_path)
    fresh, _, _ = _learner(config, seed=5)
    fresh.load_state_dict(learner.state_dict())
    for a, b in zip(fresh.target_actor.parameters(), learner.target_actor.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    assert not all(
        torch.equal(a, b) for a, b in zip(learner.target_actor.parameters(), learner.actor.parameters(), strict=True)
    )
