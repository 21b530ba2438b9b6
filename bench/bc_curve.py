"""Learning curve of behaviour cloning on a continuous dataset: success rate per update count.

Fits the offline learners' tanh-Gaussian actor (same widths and learning rate as the quick preset's CQL actor) to
the dataset's actions by maximum likelihood, with no reward and no critic, and evaluates its mean action every
``--every`` updates as ``oracle_curve.py`` does. It answers "does imitating the data solve the task?": a dataset
that mixes a risky and a risk-averse behaviour policy gives two action modes at the states they share, and one
Gaussian fitted to both averages them.

    MINARI_DATASETS_PATH=... PYTHONPATH=.:bench python bench/bc_curve.py --dataset risky/pointmaze/layout1-v1 \\
        --updates 4000 --every 1000 --episodes 20 --seed 0 [--episode-fraction 0.5]

``--episode-fraction f`` fits on a random f of the dataset's episodes (whole episodes, drawn with ``--seed``): the
curve's trend over f says whether more data of the same kind would help. ``--obs-columns N`` keeps only the first N
observation entries (RiskyAnt: 29 drops the contact forces) and ``--standardise`` scales each entry to zero mean
and unit std over the dataset, as CORL's BC does; the evaluated policy sees its observations the same way.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from reward_normalisation import ObservationTransform, TransformedInputs, offline_setup, rebuilt, rollouts

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos.methods.presets import CQL, TRAIN
from drlhf_algos.offline import OfflineDataset
from drlhf_algos.offline.networks import TanhGaussianActor, adam
from drlhf_algos.offline.policies import ActorPolicy

# Dataset actions on the box's faces have log-density -inf under a tanh-squashed Gaussian: pull them inside.
_INSIDE = 1e-4


def episode_subset(dataset: OfflineDataset, fraction: float, rng: np.random.Generator) -> OfflineDataset:
    """A random ``fraction`` of ``dataset``'s episodes (at least one), whole and in their order."""
    episode = np.concatenate([[0], np.cumsum(dataset.episode_ends)[:-1]])  # episode index of each transition
    n_episodes = int(dataset.episode_ends.sum())
    keep = rng.choice(n_episodes, size=max(1, round(fraction * n_episodes)), replace=False)
    return rebuilt(dataset, np.isin(episode, keep))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="risky/pointmaze/layout1-v1")
    parser.add_argument("--updates", type=int, default=4000)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lr", type=float, default=None, help="actor learning rate; default: the quick CQL actor's")
    parser.add_argument("--hidden", type=int, nargs="+", default=None, help="hidden widths; default: the quick actor's")
    parser.add_argument("--episode-fraction", type=float, default=1.0, help="fit on this share of the episodes")
    parser.add_argument("--obs-columns", type=int, default=None, help="use the first N observation entries only")
    parser.add_argument("--standardise", action="store_true", help="zero-mean, unit-std observations (CORL's BC)")
    args = parser.parse_args()
    if not 0 < args.episode_fraction <= 1:
        parser.error(f"--episode-fraction must be in (0, 1], got {args.episode_fraction:g}")
    if (args.lr is not None and args.lr <= 0) or any(width < 1 for width in args.hidden or ()):
        parser.error("--lr must be positive and --hidden widths at least 1")
    torch.set_num_threads(1)
    data, make_env, dataset, bounds = offline_setup(args.dataset)
    if dataset.discrete:
        parser.error(f"{args.dataset} has discrete actions; behaviour cloning here is for continuous ones")
    columns = dataset.obs_dim if args.obs_columns is None else args.obs_columns
    if not 1 <= columns <= dataset.obs_dim:
        parser.error(f"--obs-columns must be in [1, {dataset.obs_dim}], got {columns}")
    config, batch_size = CQL["quick"], TRAIN["quick"].batch_size
    hidden, lr = tuple(args.hidden or config.hidden), args.lr if args.lr is not None else config.actor_lr
    low, high = np.asarray(bounds["action_low"]), np.asarray(bounds["action_high"])
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    if args.episode_fraction < 1:
        dataset = episode_subset(dataset, args.episode_fraction, rng)
    transform = ObservationTransform(dataset, columns, args.standardise)
    observations = torch.from_numpy(transform(dataset.observations))
    actor = TanhGaussianActor(columns, dataset.action_dim, hidden, list(low), list(high))
    optimizer = adam(actor.parameters(), lr)
    margin = _INSIDE * (high - low) / 2
    actions = torch.from_numpy(np.clip(dataset.actions, low + margin, high - margin).astype(np.float32))
    print(
        f"{args.dataset}: behaviour cloning on {dataset.episode_ends.sum()} episodes ({len(dataset.actions)} "
        f"transitions), observation entries 0..{columns - 1}{', standardised' if args.standardise else ''}, hidden "
        f"{hidden}, lr {lr:g}, batch {batch_size}"
    )
    clock = time.perf_counter()
    for step in range(1, args.updates + 1):
        index = torch.from_numpy(dataset.sample_indices(batch_size, rng))
        squashed = (actions[index] - actor.offset) / actor.scale
        loss = -actor.distribution(observations[index]).log_prob(squashed).sum(-1).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if step % args.every == 0:
            result = rollouts(TransformedInputs(ActorPolicy(actor), transform), make_env, args.episodes, seed=10_000)
            actor.train()
            print(
                f"update {step:6d}: nll {loss.item():+.2f}  success {result['success']:.2f}  return "
                f"{result['return']:+.1f}  violations "
                f"{result['violations']:.1f}  failed end at {result['failed_end']}  "
                f"({time.perf_counter() - clock:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
