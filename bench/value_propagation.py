"""How far back from the goal the Oracle's critic has learned the value: Q against steps to go, per update count.

Trains CQL or risk-neutral CODAC (quick preset) on a dataset's true rewards, as ``bench/oracle_curve.py`` does, and
every ``--every`` updates prints the critic's value of the dataset's own actions, ``min_E Q(s_t, a_t)`` (CODAC: the
mean of ``min_E Z`` over the N midpoint fractions ``(i + 0.5) / N``), averaged over the steps of
successful episodes binned by steps to go (``T - 1 - t``), beside the true discounted return from there
(``gamma^(T-1-t)`` for a sparse goal reward), and the Spearman rank correlation of the value with the steps to go
over all those steps (-1: the value falls with every step away from the goal; the true value's is -1), and its
Spearman correlation with the true discounted return (+1 for a critic that orders the steps as the truth does;
the measure for a dense reward, where steps to go do not order the values). CQL's values
sit below the truth (its penalty); what the actor uses is their order. Where the value does not fall with the
distance, the goal's reward has not reached those states yet, and the actor there has little but the conservative
penalty (behaviour cloning) to follow.

    MINARI_DATASETS_PATH=... PYTHONPATH=.:bench python bench/value_propagation.py \\
        --dataset risky/pointmaze/layout1-v1 --updates 4000 --every 1000 [--learner codac] [--set cql_weight=1.0]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch
from reward_normalisation import config_overrides, offline_setup
from scipy.stats import spearmanr

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos.methods.presets import CODAC, CQL, TRAIN
from drlhf_algos.offline import CODACConfig, FixedRewards, make_learner, train

_BINS = (0, 5, 10, 20, 40, 80, 160, 320, 640)


def _q_data(learner, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """``min_E Q(s, a)`` of the critic at the dataset's own actions (quantile critics: the mean of ``min_E Z`` over
    the midpoint fractions, so the figure carries no sampling noise)."""
    with torch.no_grad():
        rows = learner.critic_inputs(torch.as_tensor(observations), torch.as_tensor(actions))
        if isinstance(learner.config, CODACConfig):
            n = learner.config.n_quantiles
            taus = ((torch.arange(n) + 0.5) / n).expand(rows.shape[0], n)
            return learner.critic(rows, taus).amin(0).mean(-1).numpy()
        return learner._q(learner.critic, rows).amin(0).numpy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default="risky/pointmaze/layout1-v1")
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--learner", default="cql", choices=("cql", "codac"), help="codac: risk-neutral (expectation)")
    parser.add_argument(
        "--set", nargs="+", default=[], metavar="FIELD=VALUE", help="other learner config fields, e.g. cql_weight=1.0"
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    data, _, dataset, bounds = offline_setup(args.dataset)
    rewards = FixedRewards(data.privileged.rewards)
    config = CQL["quick"] if args.learner == "cql" else dataclasses.replace(CODAC["quick"], objective="expectation")
    config = dataclasses.replace(config, **config_overrides(parser, config, args.set))
    if getattr(config, "objective", "expectation") != "expectation":
        parser.error("--set objective: only expectation (a static-CVaR critic also takes a threshold input)")
    learner = make_learner(config, dataset, rewards, seed=args.seed, **bounds)
    # Per-episode sums from the end, by the dataset's own episode walk: the steps of episodes that end at the goal
    # (a termination), their steps to go, and their true discounted returns.
    reaches = dataset.returns_to_go(dataset.terminals.astype(np.float64), 1.0) > 0
    togo = (dataset.returns_to_go(np.ones(len(dataset)), 1.0) - 1)[reaches]
    truth = dataset.returns_to_go(rewards.expected, config.gamma)[reaches]
    observations, actions = dataset.observations[reaches], dataset.actions[reaches]
    bins = [(lo, hi) for lo, hi in zip(_BINS[:-1], _BINS[1:], strict=True) if np.any((togo >= lo) & (togo < hi))]
    masks = [(togo >= lo) & (togo < hi) for lo, hi in bins]
    print(f"{args.dataset}: {args.learner} {args.set}, seed {args.seed}; {len(togo)} steps of goal-reaching episodes")
    print("steps to go      " + "".join(f"{f'{lo}-{hi - 1}':>9}" for lo, hi in bins))
    truths = "".join(f"{truth[m].mean():9.3f}" for m in masks)
    print(f"true return      {truths}   Spearman(Q, steps to go), (Q, true return)")

    def on_update(step, metrics):
        if step % args.every == 0:
            q = _q_data(learner, observations, actions)
            rho, rho_truth = spearmanr(q, togo).statistic, spearmanr(q, truth).statistic
            values = "".join(f"{q[m].mean():9.3f}" for m in masks)
            print(f"Q at {step:6d}     {values}   {rho:+.2f}  {rho_truth:+.2f}", flush=True)

    schedule = dataclasses.replace(TRAIN["quick"], n_updates=args.updates, checkpoint_every=args.updates)
    train(learner, dataset, rewards, schedule, seed=args.seed, on_update=on_update)


if __name__ == "__main__":
    main()
