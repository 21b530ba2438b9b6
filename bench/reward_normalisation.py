"""Effect of the reward normalisation (``drlhf_algos.offline.normalise``) on offline RL from a learned reward.

Per seed: fit the quick-preset reward model on the dataset's preferences, relabel every transition, then train the
quick-preset offline learner on the model's per-step means under each normalisation mode (``none``, ``standardise``,
``cost``; the same reward model for all three) and evaluate the greedy / mean-action policy, counting
``info["success"]`` (reached the goal), returns and violations. Prints the raw per-step means (their sign is the
offset Bradley-Terry leaves free) and one line per (seed, mode).

    MINARI_DATASETS_PATH=... PYTHONPATH=. python bench/reward_normalisation.py --dataset risky/gridworld-layout1-v0
    ... --dataset risky/pointmaze-layout1-v0 --learner cql --updates 2000 --seeds 0 123
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import time

import gymnasium as gym
import minari
import numpy as np
import torch

import risky_envs  # noqa: F401  (registers the envs)
from drlhf_algos import evaluate
from drlhf_algos.methods.presets import CODAC, CQL, TRAIN, method_config
from drlhf_algos.offline import MeanRewards, OfflineDataset, learned_policy, make_learner, normalise_rewards
from drlhf_algos.offline import train as train_offline
from drlhf_algos.preferences import from_minari
from drlhf_algos.reward import fit_reward_model, relabel


def offline_setup(dataset_id: str):
    """The dataset's preference data, an evaluation-env factory (the env its metadata records, observations
    flattened), the offline dataset and the action bounds ``make_learner`` needs."""
    data = from_minari(dataset_id)
    recorded = minari.load_dataset(dataset_id)

    def make_env():
        return gym.wrappers.FlattenObservation(recorded.recover_environment())

    dataset = OfflineDataset(
        data.observations, data.actions, data.next_observations(), data.terminations, data.truncations
    )
    bounds = {}
    if data.num_actions is None:
        space = make_env().action_space
        bounds = {"action_low": space.low, "action_high": space.high}
    return data, make_env, dataset, bounds


def rebuilt(dataset: OfflineDataset, rows=slice(None), observe=None) -> OfflineDataset:
    """``dataset``'s transitions at ``rows`` (whole episodes), with ``observe`` applied to both observation arrays."""
    observe = observe or (lambda obs: obs)
    return OfflineDataset(
        observe(dataset.observations[rows]),
        dataset.actions[rows],
        observe(dataset.next_observations[rows]),
        dataset.terminals[rows],
        dataset.episode_ends[rows] & ~dataset.terminals[rows],  # the other episode ends: truncations
    )


class ObservationTransform:
    """``(obs[..., :columns] - mean) / std`` in float32: the first ``columns`` entries, standardised over a dataset
    (CORL's state normalisation, std + 1e-3) or passed through."""

    def __init__(self, dataset: OfflineDataset, columns: int | None = None, standardise: bool = True):
        self.columns = dataset.obs_dim if columns is None else columns
        observations = dataset.observations[:, : self.columns].astype(np.float32)
        self.mean = observations.mean(0) if standardise else np.zeros(self.columns, np.float32)
        self.std = observations.std(0) + 1e-3 if standardise else np.ones(self.columns, np.float32)

    def __call__(self, obs) -> np.ndarray:
        return (np.asarray(obs, dtype=np.float32)[..., : self.columns] - self.mean) / self.std


class TransformedInputs:
    """A policy that sees each observation through ``transform``; everything else is the wrapped policy's."""

    def __init__(self, policy, transform: ObservationTransform):
        self._policy, self._transform = policy, transform

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self._policy.predict(self._transform(observation), state, episode_start, deterministic)

    def __getattr__(self, name):
        return getattr(self._policy, name)


def config_overrides(parser: argparse.ArgumentParser, config, items: list[str]) -> dict:
    """``--set FIELD=VALUE`` items -> {field: value} for a learner config; a bad item is a parser error."""
    fields, changes = {field.name for field in dataclasses.fields(config)}, {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in fields:
            parser.error(f"--set {item!r}: expected FIELD=VALUE with FIELD one of {sorted(fields)}")
        try:
            changes[name] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            parser.error(f"--set {item!r}: VALUE must be a Python literal (1.0, False, None, (128, 128))")
    return changes


def rollouts(policy, make_env, episodes: int, seed: int, deterministic: bool = True) -> dict:
    """Success rate, mean return and mean violations of ``policy`` over ``episodes`` episodes of
    :func:`drlhf_algos.evaluate` (which resets the policy and feeds a static-CVaR policy its rewards), and the
    median of the first two observation entries where the failed episodes ended (None if none failed). For a
    static-CVaR policy also ``threshold``: where its threshold q went relative to the range its networks were
    trained on (share of steps outside it, median first step outside, largest |q| scaled to [-1, 1] over it)."""
    last, scaled = {}, {}  # episode -> its last observation's first two entries; episode -> scaled q per step
    scaler = getattr(policy, "scaler", None)

    def on_step(episode, obs, info):
        last[episode] = np.asarray(obs, dtype=float)[:2]
        if scaler is not None and policy.threshold is not None:  # None before an episode's first action
            q = torch.as_tensor(policy.threshold[:1], dtype=torch.float64, device=scaler.bounds.device)
            scaled.setdefault(episode, []).append(float(scaler.normalised(q)))

    result = evaluate(policy, make_env, n_episodes=episodes, seed=seed, deterministic=deterministic, on_step=on_step)
    failed = [last[i] for i, success in enumerate(result.episode_successes) if not success]
    out = {
        "success": float(np.mean(result.episode_successes)),
        "return": float(np.mean(result.episode_rewards)),
        "violations": float(np.mean(result.episode_violations)),
        "failed_end": np.median(failed, axis=0).round(2).tolist() if failed else None,
    }
    if scaled:
        outside = [np.abs(np.asarray(v)) > 1 for v in scaled.values()]
        exits = [int(np.argmax(o)) for o in outside if o.any()]
        out["threshold"] = (
            f"q outside its range on {np.mean(np.concatenate(outside)):.0%} of steps, first at step "
            f"{int(np.median(exits)) if exits else None} (median), max |scaled q| "
            f"{max(np.abs(v).max() for v in scaled.values()):.3g}"
        )
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="risky/gridworld-layout1-v0")
    parser.add_argument("--reward-of", default="RLHF", help="paper method whose quick reward model is fitted")
    parser.add_argument("--learner", default="cql", choices=("cql", "codac"))
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 123])
    parser.add_argument("--modes", nargs="+", default=["none", "standardise", "cost"])
    args = parser.parse_args()
    torch.set_num_threads(1)
    data, make_env, dataset, bounds = offline_setup(args.dataset)
    base = {"cql": CQL, "codac": CODAC}[args.learner]["quick"]
    if args.learner == "codac":
        base = dataclasses.replace(base, objective="expectation")
    train_config = dataclasses.replace(TRAIN["quick"], n_updates=args.updates, checkpoint_every=args.updates)
    print(
        f"{args.dataset}: {len(dataset)} transitions; {args.reward_of} reward, {args.learner} quick, "
        f"{args.updates} updates, {args.episodes} evaluation episodes"
    )
    for seed in args.seeds:
        clock = time.perf_counter()
        model = fit_reward_model(data, method_config(args.reward_of, "quick").reward, seed=seed)
        labels = relabel(model, data)
        m = labels.mean
        print(
            f"seed {seed}: reward model {time.perf_counter() - clock:.0f} s; per-step mean reward: mean {m.mean():+.3f}"
            f" std {m.std():.3f} min {m.min():+.3f} max {m.max():+.3f} (positive on {np.mean(m > 0):.0%} of steps)"
        )
        for mode in args.modes:
            clock = time.perf_counter()
            source, normaliser = normalise_rewards(MeanRewards(labels.mean), mode)
            record = normaliser.record()
            config = dataclasses.replace(base, reward_normalisation=mode)
            learner = make_learner(config, dataset, source, seed=seed, **bounds)
            train_offline(learner, dataset, source, train_config, seed=seed)
            result = rollouts(learned_policy(learner), make_env, args.episodes, seed=10_000 + seed)
            print(
                f"  {mode:12s} offset {record['offset']:+.3f} scale {record['scale']:.3f}: success "
                f"{result['success']:.2f}  return {result['return']:+.2f}  violations {result['violations']:.2f}"
                f"  ({time.perf_counter() - clock:.0f} s)",
                flush=True,
            )


if __name__ == "__main__":
    main()
