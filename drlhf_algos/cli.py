"""The ``drlhf`` command line: ``train`` one run, ``bench`` a matrix of envs x methods x seeds, ``report``,
``diagnose`` a dataset's (and a reward model's) calibration."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drlhf_algos.benchmark.registry import PAPER_METHOD_NAMES, available_methods, resolve_method
from drlhf_algos.benchmark.spec import PRESETS, RunSpec
from drlhf_algos.benchmark.suite import SUITE, ensure_dataset, suite_entry

PAPER_SEEDS = (0, 123, 321, 666)


def _parse_overrides(items: list[str]) -> tuple[tuple[str, object], ...]:
    """``name=value`` pairs; values are parsed as JSON where they parse (numbers, booleans), else strings."""
    pairs = []
    for item in items:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--override expects name=value, got {item!r}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        pairs.append((name, value))
    return tuple(pairs)


def _specs(args) -> list[RunSpec]:
    for name in args.methods:
        resolve_method(name)  # a bad name fails here, listing the valid ones
    overrides = _parse_overrides(args.override)
    specs = []
    for env in args.envs:
        entry = suite_entry(env)
        dataset = args.dataset or entry.dataset_id
        for method in args.methods:
            for seed in args.seeds:
                specs.append(RunSpec(entry.env_id, dataset, method, seed, args.preset, entry.env_kwargs, overrides))
    return specs


def _run(args, specs: list[RunSpec]) -> int:
    from drlhf_algos.benchmark.execute import RESULT_FILE
    from drlhf_algos.benchmark.report import build_tables, format_markdown
    from drlhf_algos.benchmark.results import load_run
    from drlhf_algos.benchmark.sweep import run_sweep

    for dataset_id in sorted({s.dataset_id for s in specs}):
        ensure_dataset(dataset_id, args.mirror)
    results = run_sweep(specs, args.results, args.backend, args.workers, args.address, progress=not args.quiet)
    records = [load_run(Path(args.results) / r["key"] / RESULT_FILE) for r in results]
    print(format_markdown(build_tables(records)))
    print(f"results in {args.results}/ (drlhf report {args.results} --out DIR for tables and figures)")
    return 0


def _report(args) -> int:
    from drlhf_algos.benchmark.report import run_report

    return run_report(args)


def _methods(args) -> int:
    for name in available_methods():
        print(name)
    return 0


def _diagnose(args) -> int:
    """``drlhf diagnose DATASET [--reward-model PATH]``: per-item evidence vs spread, as JSON and PNG."""
    from drlhf_algos.preferences import from_minari, from_npz
    from drlhf_algos.reward import load_model
    from drlhf_algos.reward.diagnostics import diagnose, write_diagnostic

    data = from_npz(args.dataset) if args.dataset.endswith(".npz") else from_minari(args.dataset)
    model = load_model(args.reward_model) if args.reward_model else None
    diagnostic = diagnose(data, model, itemisation=args.itemisation, item_radius=args.item_radius)
    json_path, png_path = write_diagnostic(diagnostic, args.out)
    print(json.dumps(diagnostic.summary(), indent=1))
    print(f"wrote {json_path} and {png_path}")
    return 0


def _add_diagnose_parser(sub) -> None:
    from drlhf_algos.reward.items import ITEMISATIONS

    diag = sub.add_parser("diagnose", help="calibration: comparisons, label disagreement and spread per MAP item")
    diag.add_argument("dataset", help="Minari dataset id with a preference table, or a .npz preference file")
    diag.add_argument("--reward-model", help="saved reward model (drlhf_algos.reward.save_model) to diagnose")
    diag.add_argument("--itemisation", choices=ITEMISATIONS, default="auto", help="MAP items (default: auto)")
    diag.add_argument("--item-radius", type=float, default=0.1, help="radius of the 'radius' itemisation")
    diag.add_argument("--out", default="diagnostic", help="folder for diagnostic.json and diagnostic.png")
    diag.set_defaults(func=_diagnose)


def _add_run_arguments(parser: argparse.ArgumentParser, many: bool) -> None:
    env_help = f"suite envs (default: RiskyGridworld-v0); valid: {', '.join(sorted(SUITE))}"
    if many:
        parser.add_argument("--envs", nargs="+", default=["RiskyGridworld-v0"], help=env_help)
        parser.add_argument("--methods", nargs="+", default=list(PAPER_METHOD_NAMES), help="methods (default: all 7)")
        parser.add_argument("--seeds", nargs="+", type=int, default=[0], help="seeds (the paper: 0 123 321 666)")
    else:
        parser.add_argument("--env", dest="envs", type=lambda s: [s], default=["RiskyGridworld-v0"], help=env_help)
        parser.add_argument("--method", dest="methods", type=lambda s: [s], required=True)
        parser.add_argument("--seed", dest="seeds", type=lambda s: [int(s)], default=[0])
    parser.add_argument("--preset", choices=PRESETS, default="quick", help="budget preset (default: quick)")
    parser.add_argument("--dataset", help="Minari dataset id to use instead of the suite's (any preference dataset)")
    parser.add_argument("--override", nargs="*", default=[], metavar="NAME=VALUE", help="e.g. train.n_updates=500")
    parser.add_argument("--results", default="runs", help="results folder, one subfolder per run (default: runs)")
    parser.add_argument("--backend", choices=("local", "ray"), default="local")
    parser.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    parser.add_argument("--workers", type=int, default=1, help="parallel runs (one torch thread each)")
    parser.add_argument("--mirror", help="download missing datasets from this mirror (default: build from recipe)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drlhf", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    train = sub.add_parser("train", help="one method on one env's dataset with one seed")
    _add_run_arguments(train, many=False)
    train.set_defaults(func=lambda args: _run(args, _specs(args)))
    bench = sub.add_parser("bench", help="a matrix of envs x methods x seeds; resumes, skipping finished runs")
    _add_run_arguments(bench, many=True)
    bench.set_defaults(func=lambda args: _run(args, _specs(args)))
    report = sub.add_parser("report", help="tables (Markdown, CSV) and figures from a results folder")
    from drlhf_algos.benchmark.report import add_report_arguments

    add_report_arguments(report)
    report.set_defaults(func=_report)
    sub.add_parser("methods", help="list the registered methods").set_defaults(func=_methods)
    _add_diagnose_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # bad names, presets, overrides, data: one clear line
        print(f"drlhf: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
