"""Updates per second of our CQL, CODAC and their discrete variants, eager and compiled, against a CORL-style loop.

Shapes (``--shape``): ``quick`` is the quick preset (batch 128, 2x128 networks, 16 quantile fractions, quantile
critics without LayerNorm, ours and the peer's alike) at PointMaze's dimensions (obs 4, act 2) and Gridworld's (63
one-hot cells, 4 actions); ``paper`` is Appendix B's (batch 256, 3x256, 32 fractions, LayerNorm) at obs 17, act 6
(continuous) and 63 / 4 (discrete). Twin critics, 10 sampled actions per state and
source (uniform, policy at s, policy at s'), one torch thread. Our CODAC runs the static-CVaR objective (the
threshold-augmented critic of D-RLHF); the peer's is risk-neutral (no threshold input, otherwise the same work).

The peer (``corl_style.py``) is the straightforward PyTorch layout of CORL's ``cql.py`` and CODAC's code: one
``nn.Module`` per critic, called once per critic and per action source. Ours run all members and all action sources
through one batched pass; ``compiled`` is ours with ``compile=True`` (``torch.compile`` of the loss computations,
forward and backward). The first compiled update includes compilation: its seconds and the break-even number of
updates (compilation / time saved per update) are printed (``--no-compile`` leaves it out). ``population xS``
(``--population``, default 4 and 8) trains S seeds as one batched population (``train_population``); its rate counts
seed-updates per second, so it compares per seed with the others. Runs alternate (ours, compiled, peer, ...) so
load changes on a shared machine hit all alike; medians are printed, then ratios against the peer. For ours (eager)
and the peer, the update's matrix products are recorded and replayed alone (``matmul_floor``): no layout of the same
products runs faster at fp32, so the peer's time over the smaller of the two floors is the ceiling of any speed-up.

Run: ``python bench/offline_update_rate.py --shape quick [--seconds 4] [--rounds 3]
[--learners cql codac dcql dcodac] [--bf16] [--population 4 8] [--no-compile]``. d3rlpy's CQL is measured too if
importable (continuous CQL only).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np
import torch
from corl_style import CorlStyleCODAC, CorlStyleCQL, CorlStyleDiscreteCODAC, CorlStyleDiscreteCQL, Shapes
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import FlopCounterMode

from drlhf_algos.offline import CODACConfig, CQLConfig, FixedRewards, OfflineDataset, make_learner
from drlhf_algos.offline.data import TransitionBatch

SHAPES = {
    "quick": dict(obs=4, act=2, n_actions=4, batch=128, hidden=(128, 128), k=10, n_tau=16, layer_norm=False),
    "paper": dict(obs=17, act=6, n_actions=4, batch=256, hidden=(256, 256, 256), k=10, n_tau=32),
}
DISCRETE_OBS = 63
PEERS = {"cql": CorlStyleCQL, "codac": CorlStyleCODAC, "dcql": CorlStyleDiscreteCQL, "dcodac": CorlStyleDiscreteCODAC}


def _d3rlpy_cql(rng, s: Shapes):
    try:
        import d3rlpy
    except ImportError:
        return None
    encoder = d3rlpy.models.VectorEncoderFactory(hidden_units=list(s.hidden))
    config = d3rlpy.algos.CQLConfig(
        batch_size=s.batch,
        n_action_samples=s.k,
        n_critics=2,
        actor_encoder_factory=encoder,
        critic_encoder_factory=encoder,
    )
    algo = config.create(device="cpu:0")
    n = 10_000
    dataset = d3rlpy.dataset.MDPDataset(
        rng.standard_normal((n, s.obs)).astype(np.float32),
        rng.uniform(-1, 1, (n, s.act)).astype(np.float32),
        rng.standard_normal(n).astype(np.float32),
        (np.arange(n) % 100 == 99),
    )
    algo.build_with_dataset(dataset)
    batches = [dataset.sample_transition_batch(s.batch) for _ in range(8)]
    state = {"i": 0}

    def step():
        algo.update(batches[state["i"] % len(batches)])
        state["i"] += 1

    return step


def _batches(rng, s: Shapes, discrete: bool, n=8):
    obs_dim, size = (DISCRETE_OBS if discrete else s.obs), 4096
    actions = rng.integers(0, s.n_actions, size) if discrete else rng.uniform(-1, 1, (size, s.act))
    data = OfflineDataset(
        rng.standard_normal((size, obs_dim)), actions, rng.standard_normal((size, obs_dim)), rng.random(size) < 0.01
    )
    rewards = FixedRewards(rng.standard_normal(size))
    batches = [data.batch(i, rewards(i, rng)) for i in (rng.integers(size, size=s.batch) for _ in range(n))]
    return data, rewards, batches


def _stepper(learner, batches):
    state = {"i": 0}

    def step():
        learner.update(batches[state["i"] % len(batches)])
        state["i"] += 1

    return step


def _rate(step, seconds: float) -> float:
    for _ in range(2):
        step()
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        count += 1
    return count / (time.perf_counter() - start)


def _flops(step) -> int:
    with FlopCounterMode(display=False) as counter:
        step()
    return counter.get_total_flops()


_MATMULS = {
    torch.ops.aten.mm.default,
    torch.ops.aten.addmm.default,
    torch.ops.aten.bmm.default,
    torch.ops.aten.baddbmm.default,
}  # every matrix product FlopCounterMode counts in these updates (checked: the recorded FLOPs equal its total)


class _MatmulRecorder(TorchDispatchMode):
    """Records the matrix products one update runs: op and each tensor argument's shape and strides."""

    def __init__(self):
        super().__init__()
        self.calls = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        if func in _MATMULS:
            layout = [(a.shape, a.stride()) if isinstance(a, torch.Tensor) else a for a in args]
            self.calls.append((func, layout))
        return func(*args, **(kwargs or {}))


def _like(layout) -> torch.Tensor:
    shape, stride = layout  # storage wide enough for any strides (slices, transposes, broadcasts)
    return torch.randn(1 + sum((n - 1) * k for n, k in zip(shape, stride, strict=True))).as_strided(shape, stride)


def matmul_floor(step, repeats: int = 5) -> float:
    """Seconds that one update's matrix products alone take, replayed on random tensors of the same shapes and
    strides: the time an update would take if everything else in it (elementwise work, autograd, the optimiser,
    Python) cost nothing. A layout of the same products cannot run faster than this at fp32."""
    recorder = _MatmulRecorder()
    with recorder:
        step()
    calls = [(func, [_like(a) if isinstance(a, tuple) else a for a in layout]) for func, layout in recorder.calls]
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        for func, args in calls:
            func(*args)
        best = min(best, time.perf_counter() - start)
    return best


def matmul_peak(dtype=torch.float32, size: int = 2048, repeats: int = 10) -> float:
    """Best FLOP/s of a size x size matmul (sgemm for float32)."""
    a, b = torch.randn(size, size, dtype=dtype), torch.randn(size, size, dtype=dtype)
    a @ b
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - start)
    return 2 * size**3 / best


def _contenders(name: str, s: Shapes, rng, bf16: bool, populations, compile_too: bool = True) -> tuple[dict, list]:
    discrete = name.startswith("d")
    data, rewards, batches = _batches(rng, s, discrete)
    shape = dict(hidden=s.hidden, n_sampled_actions=s.k)
    if name.endswith("codac"):
        config = CODACConfig(
            **shape,
            n_quantiles=s.n_tau,
            n_target_quantiles=s.n_tau,
            layer_norm=s.layer_norm,
            objective="static_cvar",
            threshold_range=(-5, 5),
        )
    else:
        config = CQLConfig(**shape)
    out = {"eager": make_learner(config, data, rewards), "compiled": None}
    if bf16:
        out["eager bf16"] = make_learner(dataclasses.replace(config, bf16_matmuls=True), data, rewards)
    peer_shapes = dataclasses.replace(s, obs=DISCRETE_OBS) if discrete else s
    out["CORL-style"] = PEERS[name](peer_shapes)
    if compile_too:
        out["compiled"] = make_learner(dataclasses.replace(config, compile=True), data, rewards)
    else:
        del out["compiled"]
    for population in (p for p in populations if p > 1):
        out[f"population x{population}"] = make_learner(config, data, rewards, seed=tuple(range(population)))
    return out, batches


def _population_stepper(learner, batches):
    """Steps a population on stacked batches; its rate counts seed-updates (S per call), comparable per seed."""
    n = learner.n_seeds
    rows = [[batches[(i + k) % len(batches)] for k in range(n)] for i in range(len(batches))]
    stacked = [TransitionBatch(*(torch.stack(f) for f in zip(*row, strict=True))) for row in rows]
    step = _stepper(learner, stacked)
    step.seed_updates = n
    return step


def _measure(name: str, s: Shapes, args, rng) -> dict:
    contenders, batches = _contenders(name, s, rng, args.bf16, args.population, not args.no_compile)
    steps = {
        label: (_population_stepper if label.startswith("population") else _stepper)(learner, batches)
        for label, learner in contenders.items()
    }
    if name == "cql" and (d3 := _d3rlpy_cql(rng, s)) is not None:
        steps["d3rlpy"] = d3
    start = time.perf_counter()
    if "compiled" in steps:
        steps["compiled"]()  # compilation (or a cache hit) happens here
    compile_s = time.perf_counter() - start
    flops = {label: _flops(step) for label, step in steps.items() if label in ("eager", "CORL-style")}
    floors = {label: matmul_floor(step) for label, step in steps.items() if label in ("eager", "CORL-style")}
    rates = {label: [] for label in steps}
    for _ in range(args.rounds):
        for label, step in steps.items():
            rates[label].append(_rate(step, args.seconds) * getattr(step, "seed_updates", 1))
    median = {label: statistics.median(r) for label, r in rates.items()}
    return {"median": median, "rates": rates, "flops": flops, "floors": floors, "compile_s": compile_s}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shape", choices=sorted(SHAPES), default="quick")
    parser.add_argument("--seconds", type=float, default=4.0, help="timed seconds per run")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of all contenders")
    parser.add_argument("--learners", nargs="+", choices=sorted(PEERS), default=["cql", "codac", "dcql", "dcodac"])
    parser.add_argument("--bf16", action="store_true", help="also time the opt-in bf16 matmuls")
    parser.add_argument("--population", type=int, nargs="+", default=[4, 8], help="seeds per population (1: none)")
    parser.add_argument("--no-compile", action="store_true", help="leave the compiled update out")
    args = parser.parse_args()
    s = Shapes(**SHAPES[args.shape])
    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    print(f"{args.shape} shapes: {s}; 1 torch thread; torch {torch.__version__}")
    peak = matmul_peak()
    print(f"sgemm 2048^2 peak, 1 thread: {peak / 1e9:.1f} GFLOP/s before the runs", flush=True)
    results = {}
    for name in args.learners:  # printed as each finishes, so a cut-off run still reports the learners done
        results[name] = r = _measure(name, s, args, rng)
        _report(name, r, peak)
    print(f"sgemm 2048^2 peak after the runs: {matmul_peak() / 1e9:.1f} GFLOP/s")
    print("ratios against the CORL-style loop (fp32):")
    for name, r in results.items():
        m = r["median"]
        others = [label for label in m if label != "CORL-style"]
        print(f"  {name:7s} " + "  ".join(f"{label} {m[label] / m['CORL-style']:.2f}x" for label in others))


def _report(name: str, r: dict, peak: float) -> None:
    for label, rate in r["median"].items():
        extra = ""
        if label in r["flops"]:
            extra = f"  {r['flops'][label] / 1e9:.3f} GFLOP/update, {rate * r['flops'][label] / peak:.0%} of peak"
            floor = r["floors"][label]
            extra += f"; its matmuls alone {floor * 1e3:.1f} ms = {1 / floor:.1f} upd/s ({floor * rate:.0%} of its"
            extra += " time)"
        rounds = ", ".join(f"{x:.1f}" for x in r["rates"][label])
        print(f"{name:7s} {label:11s} {rate:7.1f} upd/s  (rounds: {rounds}){extra}")
    m = r["median"]
    ceiling = 1 / (min(r["floors"].values()) * m["CORL-style"])
    print(f"{name:7s} ceiling at fp32: an update that is only these matmuls runs {ceiling:.2f}x the CORL-style loop")
    print(f"{name:7s} eager at {m['eager'] / m['CORL-style'] / ceiling:.0%} of that ceiling", flush=True)
    if "compiled" in m:
        saved = 1 / m["eager"] - 1 / m["compiled"]
        even = f"{r['compile_s'] / saved:.0f} updates" if saved > 0 else "never (compiled is not faster)"
        print(
            f"{name:7s} first compiled update (compilation) {r['compile_s']:.1f} s; break-even after {even}", flush=True
        )


if __name__ == "__main__":
    main()
