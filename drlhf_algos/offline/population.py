"""Seed populations: S independent seeds of one learner stored as one set of stacked networks.

Seed s owns members ``s*E .. s*E+E-1`` of each critic ensemble (and member s of a population actor); its random
numbers come from its own ``torch.Generator`` seeded as ``train`` seeds the global one, drawn in the order a lone
run draws them. The helpers here move states between the stacked layout and lone learners' ``state_dict``s.
"""

from __future__ import annotations

import numbers

import torch

# Entries without a seed or member dimension: the IQN cosine frequencies, the actor's action box, Adam's step
# counts and hyperparameters.
SHARED = frozenset({"cosine_freqs", "scale", "offset", "step", "param_groups"})


def take(state, index):
    """The slice ``index`` of every tensor in a (nested) state dict that carries a seed or member dimension."""
    if isinstance(state, dict):
        return {k: v if k in SHARED else take(v, index) for k, v in state.items()}
    if isinstance(state, list):
        return [take(v, index) for v in state]
    if isinstance(state, torch.Tensor) and state.dim() > 0:
        return state[index].clone()
    return state


def stack(parts: list):
    """Inverse of ``take``: lone states joined along the member dimension (tensors with one) or stacked into a seed
    dimension (a lone learner's scalars, e.g. its Lagrange multiplier)."""
    first = parts[0]
    if isinstance(first, dict):
        return {k: v if k in SHARED else stack([p[k] for p in parts]) for k, v in first.items()}
    if isinstance(first, list):
        return [stack(list(group)) for group in zip(*parts, strict=True)]
    if isinstance(first, torch.Tensor):
        return torch.cat(parts) if first.dim() > 0 else torch.stack(parts)
    return first


def copy_stacked_(stacked: torch.nn.Module, lone: list[torch.nn.Module]) -> None:
    """Set ``stacked``'s weights to the lone networks' joined member-wise (shared buffers stay as built)."""
    states = [net.state_dict() for net in lone]
    with torch.no_grad():
        for name, tensor in stacked.state_dict().items():
            if name not in SHARED:
                tensor.copy_(torch.cat([state[name] for state in states]))


def generators(seeds, device: torch.device) -> list[torch.Generator] | None:
    """One generator per seed, seeded as ``train`` seeds the global one; None for a lone learner."""
    return None if seeds is None else [torch.Generator(device).manual_seed(s) for s in seeds]


def draw(gens, kind, shape: tuple[int, ...], device) -> torch.Tensor:
    """``kind`` (``torch.rand`` / ``torch.randn``) draws: ``shape`` from the global generator alone, (S, *shape)
    from each seed's generator."""
    if gens is None:
        return kind(shape, device=device)
    return torch.stack([kind(shape, generator=g, device=device) for g in gens])


def build_stacked(seed, build) -> tuple[tuple[torch.nn.Module, ...], tuple[int, ...] | None]:
    """``build(1)``'s networks made under ``torch.manual_seed(seed)``; for several seeds, ``build(S)``'s stacked
    networks holding each seed's ``build(1)`` weights, so that each seed starts exactly where it starts alone."""
    lone = isinstance(seed, numbers.Integral)
    seeds = [int(seed)] if lone else [int(s) for s in seed]
    if not seeds:
        raise ValueError("a population needs at least one seed")
    parts = []
    for s in seeds:
        with torch.random.fork_rng():
            torch.manual_seed(s)
            parts.append(build(1))
    if lone:
        return parts[0], None
    with torch.random.fork_rng():  # its initial weights are overwritten; the global stream stays untouched
        stacked = build(len(seeds))
    for i, net in enumerate(stacked):
        copy_stacked_(net, [part[i] for part in parts])
    return stacked, tuple(seeds)


def per_seed_ranges(threshold_range, n_seeds: int) -> list[tuple[float, float]]:
    """Static CVaR's threshold range for each seed: one (low, high) for all, or one per seed."""
    ranges = list(threshold_range)
    if len(ranges) == 2 and all(isinstance(x, numbers.Real) for x in ranges):
        return [tuple(map(float, ranges))] * n_seeds  # one range for every seed
    if len(ranges) != n_seeds:
        raise ValueError(f"threshold_range gives {len(ranges)} ranges for {n_seeds} seeds")
    return [tuple(map(float, r)) for r in ranges]
