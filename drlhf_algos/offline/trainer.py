"""The offline training loop: seeded, checkpointed atomically, resumable to the bit, stopped by non-finite losses.

Randomness: batch indices and reward samples come from a numpy ``Generator``, everything inside the learners
(fractions, sampled actions, thresholds) from torch's global generator; both states go into each checkpoint
with the networks, optimisers and step, so a resumed run replays exactly the updates an uninterrupted run
makes (bitwise on the same machine and torch build, one torch thread).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from drlhf_algos._checked import CorruptFileError, load_checked, save_checked

from .config import TrainConfig
from .data import OfflineDataset, TransitionBatch
from .reward_source import RewardSource, per_seed_sources

CHECKPOINT = "checkpoint.pt"


class Learner(Protocol):
    def update(self, batch: TransitionBatch) -> dict[str, float]: ...

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


class NonFiniteLossError(RuntimeError):
    """A loss or metric became NaN or infinite; the last good checkpoint is left in place."""


def _rng_state_plain(rng: np.random.Generator) -> dict:
    # Big ints (PCG64's 128-bit state) as strings: weights_only unpickling accepts plain types only.
    state = rng.bit_generator.state
    return {
        "bit_generator": state["bit_generator"],
        "state": {k: str(v) for k, v in state["state"].items()},
        "has_uint32": state["has_uint32"],
        "uinteger": state["uinteger"],
    }


def _restore_rng(rng: np.random.Generator, plain: dict) -> None:
    rng.bit_generator.state = {**plain, "state": {k: int(v) for k, v in plain["state"].items()}}


def save_checkpoint(path: Path, step: int, learner: Learner, rng: np.random.Generator) -> None:
    cuda = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None
    _write_checkpoint(path, step, learner.state_dict(), torch.get_rng_state(), rng, cuda)


def _write_checkpoint(path: Path, step: int, learner_state: dict, torch_rng, rng: np.random.Generator, cuda=None):
    state = {"step": step, "learner": learner_state, "torch_rng": torch_rng, "numpy_rng": _rng_state_plain(rng)}
    if cuda is not None:
        state["cuda_rng"] = cuda
    save_checked(state, path)


def load_checkpoint(path: Path, learner: Learner, rng: np.random.Generator) -> int:
    """Restore learner and RNG states from ``path``; returns the step it was written at. A file that cannot be
    read or does not match its checksum raises :class:`~drlhf_algos._checked.CorruptFileError` naming it
    (checkpoints written before checksums were kept are read as they are)."""
    state = load_checked(path, map_location=getattr(learner, "device", "cpu"), required=False)
    learner.load_state_dict(state["learner"])
    torch.set_rng_state(state["torch_rng"].cpu())
    if "cuda_rng" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda_rng"]])
    _restore_rng(rng, state["numpy_rng"])
    return int(state["step"])


def _resume(path: Path, learner: Learner, rng: np.random.Generator) -> int:
    """The step of ``path``'s checkpoint, restored; a corrupted one is refused (before anything is loaded) with a
    warning, removed, and training starts over from update 0."""
    try:
        return load_checkpoint(path, learner, rng)
    except CorruptFileError as err:
        warnings.warn(f"{err}; training again from update 0", stacklevel=3)
        path.unlink()
        return 0


def train(
    learner: Learner,
    dataset: OfflineDataset,
    rewards: RewardSource,
    config: TrainConfig,
    seed: int,
    run_dir: str | os.PathLike | None = None,
    on_update: Callable[[int, dict[str, float]], None] | None = None,
) -> dict[str, float]:
    """Run ``config.n_updates`` updates of ``learner`` on batches of ``dataset`` with rewards from ``rewards``.

    With ``run_dir``, a checkpoint is written there every ``checkpoint_every`` updates and at the end, and a run
    finding one resumes from it (a finished run returns at once). ``on_update(step, metrics)`` is called after
    each update (logging). Returns the last update's metrics ({} when resumed already finished).
    Raises ``NonFiniteLossError`` naming the quantity when a metric is not finite.
    """
    if len(rewards.expected) != len(dataset):
        raise ValueError(f"rewards cover {len(rewards.expected)} transitions, the dataset has {len(dataset)}")
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)  # seeds the CUDA generators too
    path = Path(run_dir) / CHECKPOINT if run_dir is not None else None
    step = 0
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists():
            step = _resume(path, learner, rng)
    metrics: dict[str, float] = {}
    progress = _progress(config, step)
    while step < config.n_updates:
        indices = dataset.sample_indices(config.batch_size, rng)
        batch = dataset.batch(indices, rewards(indices, rng))
        metrics = learner.update(batch.to(learner.device) if hasattr(learner, "device") else batch)
        step += 1
        bad = [name for name, value in metrics.items() if not math.isfinite(value)]
        if bad:
            kept = f"; the last good checkpoint {path} is kept" if path is not None and path.exists() else ""
            raise NonFiniteLossError(f"non-finite {', '.join(bad)} at update {step} ({metrics}){kept}")
        if on_update is not None:
            on_update(step, metrics)
        if path is not None and (step % config.checkpoint_every == 0 or step == config.n_updates):
            save_checkpoint(path, step, learner, rng)
        if progress is not None:
            progress.update(1)
    if progress is not None:
        progress.close()
    return metrics


def train_population(
    learner,
    dataset: OfflineDataset,
    rewards: RewardSource | Sequence[RewardSource],
    config: TrainConfig,
    run_dirs: Sequence[str | os.PathLike] | None = None,
    on_update: Callable[[int, dict[str, list[float]]], None] | None = None,
) -> dict[str, list[float]]:
    """``train`` for a population learner (one built with a sequence of seeds), all seeds at once.

    Seed s draws its batch indices and reward samples from ``np.random.default_rng(seeds[s])`` and its learner's
    random numbers from its own generator, in the order ``train(seed=seeds[s])`` draws them, so each seed follows
    the run it would make alone up to float rounding (batched matmuls round differently from a lone learner's; the
    test states the tolerance). ``rewards`` is one reward source for every seed or one per seed (each seed's own
    reward model). With ``run_dirs`` (one per seed), each seed's checkpoints are written there in ``train``'s
    format, so the population resumes from them (all at the same step) and a lone run can resume from its seed's.
    Metrics are per seed; a non-finite one raises ``NonFiniteLossError`` naming the seed.
    """
    seeds = getattr(learner, "seeds", None)
    if seeds is None:
        raise ValueError("train_population needs a learner built with a sequence of seeds; use train for one seed")
    sources = per_seed_sources(rewards, len(seeds))
    for s, source in zip(seeds, sources, strict=True):
        if len(source.expected) != len(dataset):
            raise ValueError(
                f"seed {s}: rewards cover {len(source.expected)} transitions, the dataset has {len(dataset)}"
            )
    if run_dirs is not None and len(run_dirs) != len(seeds):
        raise ValueError(f"{len(run_dirs)} run_dirs for {len(seeds)} seeds")
    rngs = [np.random.default_rng(s) for s in seeds]
    paths = [Path(d) / CHECKPOINT for d in run_dirs] if run_dirs is not None else None
    step = _resume_population(learner, paths, rngs) if paths is not None else 0
    metrics: dict[str, list[float]] = {}
    progress = _progress(config, step)
    while step < config.n_updates:
        batches = []
        for rng, source in zip(rngs, sources, strict=True):
            indices = dataset.sample_indices(config.batch_size, rng)
            batches.append(dataset.batch(indices, source(indices, rng)))
        stacked = TransitionBatch(*(torch.stack(field) for field in zip(*batches, strict=True)))
        metrics = learner.update(stacked.to(learner.device))
        step += 1
        bad = [
            f"{name} of seed {seed}"
            for name, values in metrics.items()
            for seed, value in zip(seeds, values, strict=True)
            if not math.isfinite(value)
        ]
        if bad:
            raise NonFiniteLossError(
                f"non-finite {', '.join(bad)} at update {step} ({metrics}); the last good checkpoints are kept"
            )
        if on_update is not None:
            on_update(step, metrics)
        if paths is not None and (step % config.checkpoint_every == 0 or step == config.n_updates):
            for s, (path, rng) in enumerate(zip(paths, rngs, strict=True)):
                lone_state, generator_state = learner.member_state(s)
                if learner.device.type == "cuda":  # a lone CUDA run draws from its device's generator
                    _write_checkpoint(path, step, lone_state, torch.get_rng_state(), rng, _cuda_states(generator_state))
                else:
                    _write_checkpoint(path, step, lone_state, generator_state, rng)
        if progress is not None:
            progress.update(1)
    if progress is not None:
        progress.close()
    return metrics


def _resume_population(learner, paths: list[Path], rngs: list[np.random.Generator]) -> int:
    """Load every seed's checkpoint (none, or all at the same step); returns that step."""
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
    found = [path.exists() for path in paths]
    if not any(found):
        return 0
    if not all(found):
        missing = [str(p) for p, f in zip(paths, found, strict=True) if not f]
        raise ValueError(f"some seeds of the population have checkpoints and some not (missing: {', '.join(missing)})")
    states = [load_checked(path, map_location="cpu", required=False) for path in paths]
    device = learner.device
    steps = {int(state["step"]) for state in states}
    if len(steps) > 1:
        listing = ", ".join(f"{p}: {int(st['step'])}" for p, st in zip(paths, states, strict=True))
        raise ValueError(f"the population's checkpoints are at different steps ({listing})")
    generators = [
        state["cuda_rng"][device.index or 0] if device.type == "cuda" else state["torch_rng"] for state in states
    ]
    learner.load_member_states([_to(state["learner"], device) for state in states], generators)
    for state, rng in zip(states, rngs, strict=True):
        _restore_rng(rng, state["numpy_rng"])
    return steps.pop()


def _progress(config: TrainConfig, start: int):
    if not config.progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=config.n_updates, initial=start, desc="offline updates", leave=False)


def _cuda_states(generator_state: torch.Tensor) -> list[torch.Tensor]:
    """A population member's CUDA generator state as a lone run's ``cuda_rng`` (every device; the learner's is the
    current one, the others as they are)."""
    states = torch.cuda.get_rng_state_all()
    states[torch.cuda.current_device()] = generator_state
    return states


def _to(state, device: torch.device):
    """A (nested) state dict's tensors on ``device``."""
    if isinstance(state, dict):
        return {k: _to(v, device) for k, v in state.items()}
    if isinstance(state, list):
        return [_to(v, device) for v in state]
    return state.to(device) if isinstance(state, torch.Tensor) else state
