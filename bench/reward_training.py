"""Reward-model throughput at the quick-preset sizes: training (segment pairs/s) and relabelling (transitions/s).

Synthetic data, segment length 100 (the paper's length for PointMaze, Swimmer and Ant), obs_dim 17, act_dim 8, one
torch thread. The peer run in the same script is the E-RLHF ensemble (5 members) trained as one grouped computation
against the same 5 members trained one after another in a Python loop; the last line is that speed-up.

Run: ``PYTHONPATH=. python bench/reward_training.py``
"""

from __future__ import annotations

import dataclasses
import time

import torch

from drlhf_algos.methods.presets import BRADLEY_TERRY, DISTRIBUTIONAL
from drlhf_algos.preferences.synthetic import synthetic_preferences
from drlhf_algos.reward import (
    EnsembleConfig,
    MLPConfig,
    fit_beta_prior,
    fit_bradley_terry,
    fit_distributional,
    fit_ensemble,
    relabel,
)

STEPS = 20


def _rate(fn, units: float) -> float:
    start = time.perf_counter()
    fn()
    return units / (time.perf_counter() - start)


def main() -> None:
    torch.set_num_threads(1)
    data = synthetic_preferences(
        num_episodes=60, episode_length=500, segment_length=100, num_pairs=1000, obs_dim=17, act_dim=8, seed=0
    )
    print(
        f"data: {data.num_transitions} transitions, {data.num_pairs} pairs, segment length 100, "
        f"obs_dim 17, act_dim 8; {STEPS} steps per figure, 1 torch thread (machine shared and loaded)"
    )
    quick = BRADLEY_TERRY["quick"]
    bt = {"mlp": dataclasses.replace(quick, network=MLPConfig(hidden_dim=64, num_layers=2)), "transformer": quick}
    models, rates = {}, {}
    for name, config in bt.items():
        fit_bradley_terry(data, dataclasses.replace(config, steps=2), seed=0)  # warm-up
        config = dataclasses.replace(config, steps=STEPS)
        rates[name] = _rate(
            lambda c=config, n=name: models.__setitem__(n, fit_bradley_terry(data, c, seed=0)),
            STEPS * config.batch_size,
        )
        print(
            f"train BT {name:12s}: {rates[name]:8.1f} segment pairs/s ({rates[name] / config.batch_size:.1f} steps/s)"
        )
    for name, config in bt.items():
        ens = EnsembleConfig(member=dataclasses.replace(config, steps=STEPS))
        rate = _rate(
            lambda e=ens, n=name: models.__setitem__("ens_" + n, fit_ensemble(data, e, seed=0)),
            STEPS * config.batch_size,
        )
        print(f"train E-RLHF x5 {name:4s}: {rate:8.1f} segment pairs/s per member")
    beta = dataclasses.replace(DISTRIBUTIONAL["quick"].beta_prior, steps=STEPS)
    rate = _rate(lambda: fit_beta_prior(data, beta, seed=0), STEPS * beta.batch_size)
    print(f"train Beta prior     : {rate:8.1f} segment pairs/s")
    dist = dataclasses.replace(DISTRIBUTIONAL["quick"], prior="uniform", steps=STEPS, refine_every=STEPS)
    rate = _rate(lambda: models.__setitem__("dist", fit_distributional(data, dist, seed=0)), STEPS * dist.batch_size)
    print(f"train distributional : {rate:8.1f} segments/s (incl. one refinement round over all segments)")
    for name in ("mlp", "transformer", "ens_mlp", "dist"):
        rate = _rate(lambda n=name: relabel(models[n], data), data.num_transitions)
        print(f"relabel {name:13s}: {rate:10.0f} transitions/s")

    member = dataclasses.replace(quick, steps=STEPS)
    batched = _rate(lambda: fit_ensemble(data, EnsembleConfig(member=member), seed=0), 1.0)
    looped = _rate(lambda: [fit_bradley_terry(data, member, seed=s) for s in range(5)], 1.0)
    print(f"ensemble x5 transformer: batched {1 / batched:.2f} s, Python loop over members {1 / looped:.2f} s")
    print(f"batched / looped ensemble training speed: {batched / looped:.2f}")


if __name__ == "__main__":
    main()
