"""The ``drlhf`` command line: ``train`` one run, ``bench`` a matrix of envs x methods x seeds, ``report``,
``diagnose`` a dataset's (and a reward model's) calibration, ``phase-cell`` its closed-form answer of expectation
against CVaR under the posterior.

Every error ends in one ``drlhf: error:`` line naming what it came from (the file, the field, the run key and
method) and exit status 2; ``--debug`` shows the traceback instead. What can be checked before any work is:
names, overrides and the configs they give, seeds, workers, duplicates, the results folder, the datasets."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from drlhf_algos.benchmark.api import RESULT_FILE, RunSpec
from drlhf_algos.benchmark.execute import resolve_config
from drlhf_algos.benchmark.registry import PAPER_METHODS, available_methods
from drlhf_algos.benchmark.suite import SUITE, check_dataset_env, ensure_dataset, suite_entry
from drlhf_algos.config import PRESETS, leaf_paths, parse_overrides

DEFAULT_ENV = "RiskyGridworld-v1"  # the maps with an open risky area (README: the v1 maps)


def _count(text: str) -> int:
    """An argparse type: an integer >= 1 (``--workers``)."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _seed(text: str) -> int:
    """An argparse type: a seed in [0, 2**32), what numpy's and torch's generators all accept."""
    value = int(text)
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"seeds must be in [0, 2**32), got {text:.30}")
    return value


def _check_plan(args) -> None:
    """The checks of a run's arguments that need no dataset: duplicates and the results folder."""
    for name, values in (("--seeds", args.seeds), ("--methods", args.methods), ("--envs", args.envs or [])):
        repeated = sorted({str(v) for v in values if list(values).count(v) > 1})
        if repeated:
            raise ValueError(f"{name}: {', '.join(repeated)} given more than once (each run is made once)")
    results = Path(args.results)
    if results.exists() and not results.is_dir():
        raise ValueError(f"--results {results} is a file, not a results folder")


def _datasets(args) -> list[tuple[str | None, str]]:
    """``(suite env name or None, dataset id)`` pairs to run on; a bad env name fails here."""
    if args.dataset:
        return [(name, args.dataset) for name in (args.envs or [None])]
    return [(name, suite_entry(name).dataset_id) for name in (args.envs or [DEFAULT_ENV])]


def _specs(args) -> list[RunSpec]:
    """The runs asked for, checked before any work: method names, overrides per method, env names; then the
    datasets are provided and each run's env is read from its dataset's metadata."""
    from drlhf_algos.dataset_env import dataset_env
    from drlhf_algos.preferences import dataset_digest

    _check_plan(args)
    overrides = parse_overrides(args.override)
    # resolved once, here: a bad name or override fails before any work, naming the valid ones
    trees = {method: resolve_config(method, args.preset, overrides)[1] for method in args.methods}
    pairs = _datasets(args)
    specs = []
    for name, dataset_id in pairs:
        ensure_dataset(dataset_id, args.mirror)
        env = dataset_env(dataset_id)
        if name is not None and args.dataset:
            check_dataset_env(name, dataset_id, env.env_id, dict(env.env_kwargs))
        digest = dataset_digest(dataset_id, full=args.verify) or ""  # a corrupted file fails here, naming it
        for method in args.methods:
            for seed in args.seeds:
                spec = RunSpec(env.env_id, dataset_id, method, seed, args.preset, env.env_kwargs, overrides)
                specs.append(dataclasses.replace(spec.with_config(trees[method]), dataset_digest=digest))
    return specs


def _run(args) -> int:
    from drlhf_algos.benchmark.report import build_tables, format_markdown
    from drlhf_algos.benchmark.results import record_from_result
    from drlhf_algos.benchmark.sweep import run_sweep

    specs = _specs(args)
    populations = not args.seed_by_seed
    results = run_sweep(
        specs, args.results, args.backend, args.workers, args.address, not args.quiet, populations=populations
    )
    records = [record_from_result(r, Path(args.results) / r["key"] / RESULT_FILE) for r in results]
    print(format_markdown(build_tables(records)))
    for result in results if args.command == "train" else ():
        policy = Path(args.results) / result["key"] / "policy.pt"
        if policy.exists():
            print(f"policy: {policy} (drlhf_algos.load_policy)")
    print(f"results in {args.results}/ (drlhf report {args.results} --out DIR for tables and figures)")
    return 0


def _report(args) -> int:
    from drlhf_algos.benchmark.report import run_report

    return run_report(args)


def _methods(args) -> int:
    if args.config is None:
        for name in available_methods():
            print(name)
        return 0
    _, config, _ = resolve_config(args.config, args.preset, {})
    if config is None:
        print(f"{args.config} has no config tree (it takes no --override)")
        return 0
    for path in leaf_paths(config):
        value = config
        for part in path.split("."):
            value = getattr(value, part)
        print(f"{path}={value!r}")
    return 0


def _diagnosed_model(args, data):
    """The model to diagnose: loaded (``--reward-model``), or fitted as ``--method``'s resolved reward config says
    and saved to ``OUT/reward_model.pt``; None for the data alone."""
    from drlhf_algos.reward import fit_reward_model, load_model, save_model

    if args.reward_model and args.method:
        raise ValueError("--reward-model and --method: give one (a saved model, or a method whose reward to fit)")
    if args.reward_model:
        return load_model(args.reward_model)
    if not args.method:
        return None
    _, config, _ = resolve_config(args.method, args.preset, parse_overrides(args.override))
    if getattr(config, "reward", None) is None:
        raise ValueError(f"--method: {args.method} learns no reward model")
    model = fit_reward_model(data, config.reward, seed=args.seed, progress=not args.quiet)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    save_model(model, Path(args.out) / "reward_model.pt")
    return model


def _diagnose(args) -> int:
    """``drlhf diagnose DATASET [--reward-model PATH | --method NAME]``: per-item evidence vs spread, JSON and PNG."""
    import json

    from drlhf_algos.preferences import from_npz
    from drlhf_algos.preferences.plans import load_plans
    from drlhf_algos.reward.diagnostics import diagnose, write_diagnostic

    if args.dataset.endswith(".npz"):
        data, policies = from_npz(args.dataset), None
    else:
        data, policies = _dataset_policies(args.dataset)
    plans = load_plans(args.plans) if args.plans else None
    model = _diagnosed_model(args, data)
    diagnostic = diagnose(
        data, model, itemisation=args.itemisation, item_radius=args.item_radius, episode_policies=policies, plans=plans
    )
    json_path, png_path = write_diagnostic(diagnostic, args.out)
    print(json.dumps(diagnostic.summary(), indent=1))
    print(f"wrote {json_path} and {png_path}")
    return 0


def _dataset_policies(dataset_id: str):
    """A Minari dataset's preference data and the behaviour policy of each episode (None where unrecorded)."""
    import minari

    from drlhf_algos.preferences import from_minari
    from drlhf_algos.reward.classes import policies_from_metadata

    data = from_minari(dataset_id)
    return data, policies_from_metadata(minari.load_dataset(dataset_id).storage.metadata, data.episode_ids)


def _phase_cell(args) -> int:
    """``drlhf phase-cell DATASET --plans NPZ``: expectation and CVaR of both sides per pooling and normalisation."""
    import json

    from drlhf_algos._atomic import write_text_atomic
    from drlhf_algos.methods.phase_cell import phase_cell
    from drlhf_algos.preferences.plans import load_plans

    data, policies = _dataset_policies(args.dataset)
    _, config, _ = resolve_config("D-RLHF", args.preset, {})
    offline = config.offline
    plans = load_plans(args.plans)
    report = phase_cell(data, plans, policies, offline.gamma, offline.cvar_alpha, args.draws, args.seed, args.exact)
    summary = {"dataset": args.dataset, "gamma": offline.gamma, "alpha": offline.cvar_alpha, **report.summary()}
    print("| pooling | normalisation | target | E risky | E safe | CVaR risky | CVaR safe | decisive | sigma decides |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in report.rows:
        keys = ("expectation_risky", "expectation_safe", "cvar_risky", "cvar_safe")
        values = " | ".join("-" if r[k] is None else f"{r[k]:.3f}" for k in keys)
        flags = f"{'yes' if r['decisive'] else 'no'} | {'yes' if r['sigma_decides'] else 'no'}"
        print(f"| {r['pooling']} | {r['normalisation']} | {r['target']} | {values} | {flags} |")
    if args.out:
        write_text_atomic(args.out, json.dumps(summary, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


def _objective_paths(args) -> int:
    from drlhf_algos.methods.objective_report import run_objective_paths

    return run_objective_paths(args)


def _add_diagnose_parser(sub) -> None:
    from drlhf_algos.reward.items import ITEMISATIONS

    diag = sub.add_parser("diagnose", help="calibration: comparisons, label disagreement and spread per MAP item")
    diag.add_argument("dataset", help="Minari dataset id with a preference table, or a .npz preference file")
    diag.add_argument("--reward-model", help="saved reward model (drlhf_algos.reward.save_model) to diagnose")
    diag.add_argument(
        "--method", help="fit this method's reward model (its --preset config, --override) and diagnose it"
    )
    diag.add_argument("--preset", choices=PRESETS, default="quick", help="preset of --method (default: quick)")
    diag.add_argument("--override", nargs="*", default=[], metavar="PATH=VALUE", help="overrides of --method's config")
    diag.add_argument("--seed", type=int, default=0, help="seed of the --method fit (default: 0)")
    diag.add_argument("--quiet", action="store_true", help="no progress bars")
    diag.add_argument("--plans", help="behaviour policies' noise-free paths (.npz of risky-envs datasets plans)")
    diag.add_argument("--itemisation", choices=ITEMISATIONS, default="auto", help="MAP items (default: auto)")
    diag.add_argument("--item-radius", type=float, default=0.1, help="radius of the 'radius' itemisation")
    diag.add_argument("--out", default="diagnostic", help="folder for diagnostic.json and diagnostic.png")
    diag.set_defaults(func=_diagnose)


def _add_run_arguments(parser: argparse.ArgumentParser, many: bool) -> None:
    env_help = f"suite envs (default: {DEFAULT_ENV}, or the env --dataset records); valid: {', '.join(sorted(SUITE))}"
    if many:
        parser.add_argument("--envs", nargs="+", help=env_help)
        parser.add_argument("--methods", nargs="+", default=list(PAPER_METHODS), help="methods (default: all 7)")
        parser.add_argument("--seeds", nargs="+", type=_seed, default=[0], help="seeds (the paper: 0 123 321 666)")
    else:
        parser.add_argument("--env", dest="envs", type=lambda s: [s], help=env_help)
        parser.add_argument("--method", dest="methods", type=lambda s: [s], required=True)
        parser.add_argument("--seed", dest="seeds", type=lambda s: [_seed(s)], default=[0])
    parser.add_argument("--preset", choices=PRESETS, default="quick", help="budget preset (default: quick)")
    parser.add_argument("--dataset", help="Minari dataset id to use instead of the suite's; its metadata names the env")
    parser.add_argument(
        "--override",
        nargs="*",
        default=[],
        metavar="PATH=VALUE",
        help="config overrides by dotted path, e.g. train.n_updates=500 (drlhf methods --config NAME lists them)",
    )
    parser.add_argument("--results", default="runs", help="results folder, one subfolder per run (default: runs)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    parser.add_argument("--workers", type=_count, default=1, help="parallel runs (one torch thread each)")
    parser.add_argument("--mirror", help="download missing datasets from this mirror (default: build from recipe)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument(
        "--seed-by-seed",
        action="store_true",
        help="train each seed's offline learner alone, not the seeds of one method as one batched population",
    )
    parser.add_argument("--verify", action="store_true", help="hash every dataset file again before the runs")


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line (``drlhf bench: error: argument --workers: ...``), without the usage block;
    ``-h`` still shows the usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (-h for the usage)\n")


def build_parser() -> argparse.ArgumentParser:
    from drlhf_algos.benchmark.report import add_report_arguments

    parser = _Parser(prog="drlhf", description=__doc__)
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="one method on one dataset with one seed; saves the policy in its run")
    _add_run_arguments(train, many=False)
    bench = sub.add_parser("bench", help="a matrix of envs x methods x seeds; resumes, skipping finished runs")
    _add_run_arguments(bench, many=True)
    for run in (train, bench):
        run.set_defaults(func=_run)
    report = sub.add_parser("report", help="tables (Markdown, CSV) and figures from a results folder")
    add_report_arguments(report)
    report.set_defaults(func=_report)
    methods = sub.add_parser("methods", help="list the registered methods, or one method's config paths")
    methods.add_argument("--config", metavar="METHOD", help="print METHOD's config tree as PATH=VALUE lines")
    methods.add_argument("--preset", choices=PRESETS, default="quick", help="preset of --config (default: quick)")
    methods.set_defaults(func=_methods)
    _add_diagnose_parser(sub)
    cell = sub.add_parser("phase-cell", help="closed-form expectation vs CVaR of a discrete dataset's two policies")
    cell.add_argument("dataset", help="Minari dataset id (discrete actions, behaviour policies recorded)")
    cell.add_argument("--plans", required=True, help="noise-free paths (.npz of risky-envs datasets plans)")
    cell.add_argument("--preset", choices=PRESETS, default="quick", help="D-RLHF preset giving gamma and CVaR alpha")
    cell.add_argument("--draws", type=_count, default=32, help="perturb-and-MAP draws of the posterior (default: 32)")
    cell.add_argument("--seed", type=_seed, default=0, help="seed of the draws (default: 0)")
    cell.add_argument("--exact", action="store_true", help="add the exact optimum's path side (a minute or so)")
    cell.add_argument("--out", help="also write the rows and the spread per item class as JSON")
    cell.set_defaults(func=_phase_cell)
    paths = sub.add_parser("objective-paths", help="how often each Gridworld run took its objective's exact path")
    paths.add_argument("results", nargs="+", metavar="RESULTS_DIR", help="results folders written by `drlhf bench`")
    paths.add_argument("--out", metavar="DIR", help="also write table.md and runs.csv there")
    paths.add_argument(
        "--sigma-check",
        metavar="RUNS_JSON",
        help="instead: the exact path of each cell of a sigma check's runs.json, means from RESULTS_DIR's D-RLHF runs",
    )
    paths.add_argument(
        "--plans",
        nargs="+",
        metavar="ID=NPZ",
        help="with --sigma-check: each dataset's noise-free behaviour paths (`risky-envs datasets plans ID --out NPZ`)",
    )
    paths.set_defaults(func=_objective_paths)
    for command in sub.choices.values():  # `drlhf bench ... --debug` as well as `drlhf --debug bench ...`
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    return parser


DEBUG_HELP = "on an error, show its traceback instead of one line"


def error_line(err: BaseException) -> str:
    """One line for an error: its message, with the exception's type where the message alone is not enough."""
    text = " ".join(str(err).split()) or "(no message)"
    plain = isinstance(err, ValueError | RuntimeError | OSError) and not isinstance(err, NotImplementedError)
    return text if plain else f"{type(err).__name__}: {text}"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except Exception as err:  # bad names, presets, overrides, data, a failed run: one line with its context
        if args.debug:
            raise
        print(f"drlhf: error: {error_line(err)} (--debug for the traceback)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
