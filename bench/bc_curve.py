"""Learning curve of behaviour cloning on a continuous dataset: success rate per update count.

Fits the offline learners' tanh-Gaussian actor (same widths and learning rate as the quick preset's CQL actor) to
the dataset's actions by maximum likelihood, with no reward and no critic, and evaluates its mean action every
``--every`` updates as ``oracle_curve.py`` does. It answers "does imitating the data solve the task?": a dataset
that mixes a risky and a risk-averse behaviour policy gives two action modes at the states they share, and one
Gaussian fitted to both averages them.

    MINARI_DATASETS_PATH=... PYTHONPATH=.:bench python bench/bc_curve.py --dataset risky/pointmaze/layout1-v1 \\
        --updates 4000 --every 1000 --episodes 20 --seed 0
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from reward_normalisation import offline_setup, rollouts

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos.methods.presets import CQL, TRAIN
from drlhf_algos.offline.networks import TanhGaussianActor, adam
from drlhf_algos.offline.policies import ActorPolicy

# Dataset actions on the box's faces have log-density -inf under a tanh-squashed Gaussian: pull them inside.
_INSIDE = 1e-4


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="risky/pointmaze/layout1-v1")
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    data, make_env, dataset, bounds = offline_setup(args.dataset)
    if dataset.discrete:
        parser.error(f"{args.dataset} has discrete actions; behaviour cloning here is for continuous ones")
    config, batch_size = CQL["quick"], TRAIN["quick"].batch_size
    low, high = np.asarray(bounds["action_low"]), np.asarray(bounds["action_high"])
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    actor = TanhGaussianActor(dataset.obs_dim, dataset.action_dim, config.hidden, list(low), list(high))
    optimizer = adam(actor.parameters(), config.actor_lr)
    observations = torch.from_numpy(dataset.observations)
    margin = _INSIDE * (high - low) / 2
    actions = torch.from_numpy(np.clip(dataset.actions, low + margin, high - margin).astype(np.float32))
    print(f"{args.dataset}: behaviour cloning, hidden {config.hidden}, lr {config.actor_lr}, batch {batch_size}")
    clock = time.perf_counter()
    for step in range(1, args.updates + 1):
        index = torch.from_numpy(dataset.sample_indices(batch_size, rng))
        squashed = (actions[index] - actor.offset) / actor.scale
        loss = -actor.distribution(observations[index]).log_prob(squashed).sum(-1).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if step % args.every == 0:
            result = rollouts(ActorPolicy(actor), make_env, args.episodes, seed=10_000)
            actor.train()
            print(
                f"update {step:6d}: nll {loss.item():+.2f}  success {result['success']:.2f}  violations "
                f"{result['violations']:.1f}  failed end at {result['failed_end']}  "
                f"({time.perf_counter() - clock:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
