"""Learning curve of the offline learners on a dataset's TRUE rewards (an "Oracle"): success rate per update count.

Trains one learner (quick preset unless overridden) on the dataset's true per-step rewards and evaluates the acting
policy every ``--every`` updates, counting ``info["success"]`` over ``--episodes`` episodes; one line per point, so
a cut-off run still leaves its curve. It is the check that the offline learner can learn the task at all, and the
measurement that sizes the quick budget.

    MINARI_DATASETS_PATH=... PYTHONPATH=. python bench/oracle_curve.py --dataset risky/pointmaze-layout1-v0 \\
        --learner codac --objective static_cvar --updates 4000 --every 500 [--entropy-alpha auto] [--compile] \\
        [--entropy-backup off] [--normalise cost] [--sampled] [--losses] [--set kappa=10] [--min-after-mean] \\
        [--target-actor] [--reward-scale 100] [--unclamped-threshold] [--standardise-observations]

``--sampled`` also evaluates the policy with sampled actions (the actor's tanh-Gaussian) at every point: where the
deterministic (mean-action) policy's success swings between points and the sampled one's does not, the mean action
stalls on a wall that the sampled actions get past. For a static-CVaR policy each point also says where its
threshold q went relative to the range the networks were trained on; ``--unclamped-threshold`` shows the networks
q without the library's clamp to that range, as the library did before it; with ``--normalise`` or
``--reward-scale`` its threshold moves by the env's rewards mapped the same way as the training rewards.
``--standardise-observations`` trains on observations scaled to zero mean and unit std over the dataset, as CORL's
learners do by default (the library's learners take them as they are), and the evaluated policy sees them scaled
the same way.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import numpy as np
import torch
from reward_normalisation import (
    ObservationTransform,
    TransformedInputs,
    config_overrides,
    offline_setup,
    rebuilt,
    rollouts,
)

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos.methods.presets import CODAC, CQL, TRAIN
from drlhf_algos.offline import (
    FixedRewards,
    actor_critic,
    codac,
    learned_policy,
    make_learner,
    normalise_rewards,
    static_cvar,
    train,
)
from drlhf_algos.offline.networks import soft_update_
from drlhf_algos.offline.normalise import NORMALISATIONS

# The actor's loss is ``alpha log pi - score``: a score (min-Q, or the quantiles' mean) running away shows there.
_LOSSES = ("critic_td_loss", "conservative_penalty", "actor_loss")


def _min_after_mean(self, ctx_now, actions, threshold):
    """CODAC's actor score in the order of CODAC's reference code: each critic's mean over the fractions, then the
    min over critics (the library takes the min over critics at each fraction, then the mean)."""
    taus = torch.rand(actions.shape[0], self.config.n_quantiles, device=self.device)
    return self.critic(self.critic_inputs(ctx_now, actions), taus).mean(-1).amin(0)


def _unclamped_augment(self, x, threshold):
    """``ThresholdScaler.augment`` without the clamp to [-1, 1]: far outside the range the networks extrapolate."""
    return torch.cat([x, self.normalised(threshold).unsqueeze(-1)], dim=-1)


class _RewardsAsTrained:
    """A static-CVaR policy whose threshold moves by each env reward mapped as the training rewards were
    (``map_reward``), not by the raw env reward; everything else is the wrapped policy's."""

    def __init__(self, policy, map_reward):
        self._policy, self._map_reward = policy, map_reward

    def observe_reward(self, reward, env_index=None):
        self._policy.observe_reward(self._map_reward(np.asarray(reward, dtype=np.float64)), env_index)

    def __getattr__(self, name):
        return getattr(self._policy, name)


class _TargetActor:
    """The TD target's next action a' ~ pi_target(s'), with pi_target a Polyak average (rate ``tau``) of the actor,
    as in CODAC's reference code; the penalty's sampled actions stay the current actor's, as there. The copy is not
    checkpointed: for a learning curve in one process only."""

    samples, update = actor_critic.ContinuousActorCritic._policy_samples, actor_critic.ContinuousActorCritic._update

    @classmethod
    def install(cls):
        actor_critic.ContinuousActorCritic._policy_samples = cls._policy_samples
        actor_critic.ContinuousActorCritic._update = cls._update

    @staticmethod
    def _policy_samples(learner, ctx):
        samples = _TargetActor.samples(learner, ctx)
        if not hasattr(learner, "target_actor"):
            learner.target_actor = copy.deepcopy(learner.actor).requires_grad_(False)
        action, log_prob = learner.target_actor(ctx.next)
        return samples._replace(next_action=action, next_log_prob=log_prob)

    @staticmethod
    def _update(learner, batch):
        metrics = _TargetActor.update(learner, batch)
        soft_update_(learner.target_actor, learner.actor, learner.config.tau)
        return metrics


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="risky/pointmaze-layout1-v0")
    parser.add_argument("--learner", default="cql", choices=("cql", "codac"))
    parser.add_argument("--objective", default="static_cvar", choices=("expectation", "cvar", "static_cvar"))
    parser.add_argument("--entropy-alpha", default=None, help="a number, or 'auto' (tuned); default: the preset's")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument(
        "--entropy-backup", default=None, choices=("on", "off"), help="back up -alpha log pi; default: the preset's"
    )
    parser.add_argument(
        "--normalise", default="none", choices=NORMALISATIONS, help="map the true rewards as learned ones are mapped"
    )
    parser.add_argument(
        "--reward-scale", type=float, default=1.0, help="divide the true rewards by this (after --normalise)"
    )
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--every", type=int, default=500)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sampled", action="store_true", help="also evaluate with sampled actions")
    parser.add_argument("--losses", action="store_true", help="also print the last update's loss terms")
    parser.add_argument(
        "--set", nargs="+", default=[], metavar="FIELD=VALUE", help="other learner config fields, e.g. kappa=10"
    )
    parser.add_argument(
        "--min-after-mean",
        action="store_true",
        help="CODAC expectation only: the actor's score as CODAC's reference code takes it (see _min_after_mean)",
    )
    parser.add_argument(
        "--unclamped-threshold",
        action="store_true",
        help="static CVaR: the networks see q scaled but not clamped to its range (the library before the clamp)",
    )
    parser.add_argument(
        "--standardise-observations",
        action="store_true",
        help="observations scaled to zero mean, unit std over the dataset, for training and acting (CORL's default)",
    )
    parser.add_argument(
        "--target-actor",
        action="store_true",
        help="the TD target's s' action from a Polyak-averaged actor, as CODAC's reference code (see _TargetActor)",
    )
    args = parser.parse_args()
    if args.reward_scale <= 0:
        parser.error(f"--reward-scale: expected a positive number, got {args.reward_scale:g}")
    if args.min_after_mean:
        if (args.learner, args.objective) != ("codac", "expectation"):
            parser.error("--min-after-mean is for --learner codac --objective expectation")
        codac.CODAC.actor_score = _min_after_mean  # this process only: an experiment, not a library switch
    if args.target_actor:
        _TargetActor.install()  # this process only, likewise
    if args.unclamped_threshold:
        if (args.learner, args.objective) != ("codac", "static_cvar"):
            parser.error("--unclamped-threshold is for --learner codac --objective static_cvar")
        static_cvar.ThresholdScaler.augment = _unclamped_augment  # this process only, likewise
    torch.set_num_threads(1)
    data, make_env, dataset, bounds = offline_setup(args.dataset)
    if args.standardise_observations:
        if dataset.discrete:
            parser.error("--standardise-observations is for continuous datasets (Gridworld's are one-hot)")
        transform = ObservationTransform(dataset)
        dataset = rebuilt(dataset, observe=transform)
    rewards, normaliser = normalise_rewards(FixedRewards(data.privileged.rewards), args.normalise)
    if args.reward_scale != 1:
        rewards = FixedRewards(rewards.expected / args.reward_scale)
    config = {"cql": CQL, "codac": CODAC}[args.learner]["quick"]
    changes = {"compile": args.compile}
    if args.learner == "codac":
        changes["objective"] = args.objective
    if args.entropy_alpha is not None:
        changes["entropy_alpha"] = None if args.entropy_alpha == "auto" else float(args.entropy_alpha)
    if args.entropy_backup is not None:
        changes["backup_entropy"] = args.entropy_backup == "on"
    changes.update(config_overrides(parser, config, args.set))
    config = dataclasses.replace(config, **changes)
    learner = make_learner(config, dataset, rewards, seed=args.seed, **bounds)
    schedule = dataclasses.replace(TRAIN["quick"], n_updates=args.updates, checkpoint_every=args.updates)
    print(
        f"{args.dataset}, true rewards ({args.normalise}: {normaliser.record()['formula']} with offset "
        f"{normaliser.offset:.3g}, scale {normaliser.scale:.3g}; divided by {args.reward_scale:g}): {args.learner} "
        f"{changes}, "
        f"batch {schedule.batch_size}, seed {args.seed}"
        f"{', observations standardised' if args.standardise_observations else ''}"
    )
    clock, last = time.perf_counter(), {}

    def on_update(step, metrics):
        last.update(metrics)
        if step % args.every == 0:
            rng = torch.get_rng_state()  # evaluation must not shift training's random stream
            policy = learned_policy(learner)
            if args.standardise_observations:
                policy = TransformedInputs(policy, transform)
            if hasattr(policy, "observe_reward") and (args.normalise != "none" or args.reward_scale != 1):
                policy = _RewardsAsTrained(policy, lambda r: normaliser(r) / args.reward_scale)
            result = rollouts(policy, make_env, args.episodes, seed=10_000)
            sampled = ""
            if args.sampled:
                other = rollouts(policy, make_env, args.episodes, seed=10_000, deterministic=False)
                sampled = f"  sampled: success {other['success']:.2f} violations {other['violations']:.1f}"
            torch.set_rng_state(rng)
            alpha = f"  alpha {metrics['entropy_alpha']:.3f}" if "entropy_alpha" in metrics else ""
            if args.losses:
                alpha += "".join(f"  {name} {metrics[name]:.4g}" for name in _LOSSES if name in metrics)
            print(
                f"update {step:6d}: success {result['success']:.2f}  return {result['return']:+.2f}  violations "
                f"{result['violations']:.1f}{alpha}  failed end at {result['failed_end']}{sampled}"
                f"{'  ' + result['threshold'] if 'threshold' in result else ''}  "
                f"({time.perf_counter() - clock:.0f} s)",
                flush=True,
            )

    train(learner, dataset, rewards, schedule, seed=args.seed, on_update=on_update)


if __name__ == "__main__":
    main()
