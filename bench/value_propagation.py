"""How far back from the goal the Oracle's critic has learned the value: Q against steps to go, per update count.

Trains one learner (quick preset) on a dataset's true rewards, as ``bench/oracle_curve.py`` does, and every
``--every`` updates prints the critic's value of the dataset's own actions, ``min_E Q(s_t, a_t)``, averaged over
the steps of successful episodes binned by steps to go (``T - 1 - t``), beside the true discounted return
``gamma^(T-1-t)`` of a sparse goal reward, and the Spearman rank correlation of the value with the steps to go
over all those steps (-1: the value falls with every step away from the goal; the true value's is -1). CQL's values
sit below the truth (its penalty); what the actor uses is their order. Where the value does not fall with the
distance, the goal's reward has not reached those states yet, and the actor there has little but the conservative
penalty (behaviour cloning) to follow.

    MINARI_DATASETS_PATH=... PYTHONPATH=.:bench python bench/value_propagation.py \\
        --dataset risky/pointmaze/layout1-v1 --learner cql --updates 4000 --every 1000
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch
from reward_normalisation import offline_setup
from scipy.stats import spearmanr

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos.methods.presets import CODAC, CQL, TRAIN
from drlhf_algos.offline import FixedRewards, make_learner, train

_BINS = (0, 5, 10, 20, 40, 80, 160, 320, 640)


def _steps_to_go(data) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices of the steps of episodes that end in a termination (the goal), and their steps to go."""
    ends = np.flatnonzero(data.terminations | data.truncations)
    index, togo, start = [], [], 0
    for end in ends:
        if data.terminations[end]:
            steps = np.arange(start, end + 1)
            index.append(steps)
            togo.append(end - steps)
        start = end + 1
    return np.concatenate(index), np.concatenate(togo)


def _q_data(learner, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """``min_E Q(s, a)`` of the critic at the dataset's own actions (CODAC: the quantiles' mean)."""
    with torch.no_grad():
        obs = torch.as_tensor(observations, dtype=torch.float32)
        act = torch.as_tensor(actions, dtype=torch.float32)
        if learner.scaler is not None:
            raise SystemExit("value_propagation: use --objective expectation for CODAC (no threshold input)")
        rows = learner.critic_inputs(obs, act)
        if hasattr(learner, "_q"):
            return learner._q(learner.critic, rows).amin(0).numpy()
        taus = torch.full((rows.shape[0], 32), 0.5) + torch.linspace(-0.49, 0.49, 32)
        return learner.critic(rows, taus).mean(-1).amin(0).numpy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default="risky/pointmaze/layout1-v1")
    parser.add_argument("--learner", default="cql", choices=("cql", "codac"))
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data, _, dataset, bounds = offline_setup(args.dataset)
    rewards = FixedRewards(data.privileged.rewards)
    config = {"cql": CQL, "codac": CODAC}[args.learner]["quick"]
    changes = {"objective": "expectation"} if args.learner == "codac" else {}
    for item in args.set:
        name, _, value = item.partition("=")
        changes[name] = type(getattr(config, name))(value)
    config = dataclasses.replace(config, **changes)
    learner = make_learner(config, dataset, rewards, seed=args.seed, **bounds)
    index, togo = _steps_to_go(data)
    observations, actions = np.asarray(dataset.observations)[index], np.asarray(dataset.actions)[index]
    bins = [(lo, hi) for lo, hi in zip(_BINS[:-1], _BINS[1:], strict=True) if np.any((togo >= lo) & (togo < hi))]
    truth = [np.mean(config.gamma ** togo[(togo >= lo) & (togo < hi)]) for lo, hi in bins]
    print(f"{args.dataset}: {args.learner} {changes}, seed {args.seed}; {len(index)} steps of goal-reaching episodes")
    print("steps to go      " + "".join(f"{f'{lo}-{hi - 1}':>9}" for lo, hi in bins))
    print("gamma^to-go      " + "".join(f"{v:9.3f}" for v in truth) + "   Spearman(Q, steps to go)")

    def on_update(step, metrics):
        if step % args.every == 0:
            q = _q_data(learner, observations, actions)
            means = [np.mean(q[(togo >= lo) & (togo < hi)]) for lo, hi in bins]
            rho = spearmanr(q, togo).statistic
            print(f"Q at {step:6d}     " + "".join(f"{v:9.3f}" for v in means) + f"   {rho:+.2f}", flush=True)

    schedule = dataclasses.replace(TRAIN["quick"], n_updates=args.updates, checkpoint_every=args.updates)
    train(learner, dataset, rewards, schedule, seed=args.seed, on_update=on_update)


if __name__ == "__main__":
    main()
