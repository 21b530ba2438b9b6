"""``risky-envs datasets ...``: list, derive, build, download, info, export, checksum.

Registered on the main parser by :func:`add_parser`; imports nothing heavy until a verb runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym


def _list(args) -> int:
    from risky_envs.datasets import install, manifest
    from risky_envs.datasets.downloader import pinned_manifest_path
    from risky_envs.datasets.recipe import list_recipes

    pinned = manifest.read_manifest(pinned_manifest_path())["datasets"]
    root = install.datasets_root()
    published = list_recipes()
    for dataset_id in published:
        state = "installed" if install.is_installed(dataset_id, root) else "-"
        print(f"{dataset_id:<44}{state:<11}{'pinned' if dataset_id in pinned else 'unpinned'}")
    for dataset_id in sorted(set(install.installed_ids(root)) - set(published)):
        print(f"{dataset_id:<44}{'installed':<11}user (no published recipe)")
    return 0


def _derive(args) -> int:
    from risky_envs.datasets.derive import derive_recipe, write_recipe

    if not args.out.endswith(".json"):
        raise ValueError(f"--out {args.out}: expected a file name ending in .json (what `datasets build` reads)")
    recipe = derive_recipe(args.published_id, args.id, args.set or [])
    write_recipe(recipe, args.out)
    print(f"wrote {args.out}: {recipe.dataset_id}; build it with `risky-envs datasets build {args.out}`")
    return 0


def _warn_if_other_stack(dataset_id: str, manifest_path: str | None = None, then: str = "") -> None:
    """Print :func:`~risky_envs.datasets.manifest.stack_warning` for ``dataset_id`` (and ``then``) to stderr."""
    from risky_envs.datasets import manifest
    from risky_envs.datasets.downloader import pinned_manifest_path

    entry = manifest.read_manifest(Path(manifest_path or pinned_manifest_path()))["datasets"].get(dataset_id)
    message = manifest.stack_warning(dataset_id, entry)
    if message:
        print(f"{message}{then}", file=sys.stderr)


def _build(args) -> int:
    from risky_envs.datasets.builder import build

    for dataset_id in args.dataset_ids:
        _warn_if_other_stack(dataset_id)
        start = time.perf_counter()
        path = build(dataset_id, progress=not args.quiet)
        print(f"{path}  ({time.perf_counter() - start:.1f} s)")
    return 0


def _download(args) -> int:
    from risky_envs.datasets.downloader import download

    path = download(
        args.dataset_id,
        args.mirror,
        build_if_missing=args.build_if_missing,
        allow_unpinned=args.allow_unpinned,
        manifest_path=args.manifest,
        progress=not args.quiet,
    )
    print(path)
    return 0


def _info(args) -> int:
    from risky_envs.datasets.summary import format_summary, summarize

    summary = summarize(args.dataset_id, verify=args.verify)
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def _export(args) -> int:
    from risky_envs.datasets.export import export

    result = export(args.dataset_id, args.out, args.format, verify=args.verify)
    print(f"wrote {result['queries']} queries ({result['dropped']} left out) to {result['folder']}")
    for path in result["files"]:
        print(path)
    return 0


def _checked_entry(dataset_id: str, pinned: dict | None, force: bool) -> dict:
    """The manifest entry of an installed dataset whose files match their install record and, unless ``force``,
    the pinned entry (re-pinning other bytes over a pin would hide a corruption or a changed build)."""
    from risky_envs.datasets import install, integrity, manifest
    from risky_envs.datasets.reader import installed_folder

    try:
        folder = installed_folder(dataset_id, verify=True)
    except integrity.IntegrityError:
        if not force:
            raise
        folder = install.dataset_dir(dataset_id)
        integrity.record(folder)  # --force: the bytes as they are now become the install record
    entry = manifest.entry_for(folder)
    if pinned is not None and not force and pinned.get("files") != entry["files"]:
        files = {*pinned["files"], *entry["files"]}
        changed = sorted(rel for rel in files if pinned["files"].get(rel) != entry["files"].get(rel))
        raise ValueError(
            f"{dataset_id}: the installed {', '.join(changed)} differ from the pinned checksums; pass --force to "
            "re-pin them (a relabelled table, or a rebuild on another library stack, gives other bytes)"
        )
    return entry


def _plans(args) -> int:
    from risky_envs.datasets.plans import noise_free_paths, write_plans
    from risky_envs.datasets.recipe import load_recipe

    paths = noise_free_paths(load_recipe(args.dataset_id))
    out = write_plans(paths, args.out)
    print(f"wrote {out}: " + ", ".join(f"{v} {len(p['actions'])} steps" for v, p in paths.items()))
    return 0


def _checksum(args) -> int:
    from risky_envs.datasets import manifest
    from risky_envs.datasets.downloader import pinned_manifest_path

    path = Path(args.manifest) if isinstance(args.manifest, str) else pinned_manifest_path()
    for dataset_id in args.dataset_ids:
        then = " Pinning now records the installed versions instead." if args.manifest else ""
        _warn_if_other_stack(dataset_id, str(path), then)
        pinned = manifest.read_manifest(path)["datasets"].get(dataset_id)
        entry = _checked_entry(dataset_id, pinned if args.manifest else None, args.force)
        if not args.manifest:
            state = "unpinned" if pinned is None else ("matches" if pinned["files"] == entry["files"] else "differs")
            print(f"{dataset_id}: content {entry['content_sha256']} ({state} in {path}; --manifest to pin)")
            for rel, info in entry["files"].items():
                print(f"  {rel}  {info['size']} bytes  sha256 {info['sha256']}")
            continue
        manifest.write_entry(path, dataset_id, entry)
        print(f"pinned {dataset_id} in {path}: content {entry['content_sha256']}")
    return 0


_VERIFY_HELP = "hash every installed file again (default: only those whose size or mtime changed)"


def _guarded(verb):
    """Bad input ends with one ``error:`` line naming it and exit status 1, not a traceback."""

    def run(args) -> int:
        try:
            return verb(args)
        except (ValueError, OSError, ImportError, RuntimeError, gym.error.Error) as err:
            print(f"error: {err}", file=sys.stderr)
            return 1

    return run


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``datasets`` group and its verbs to the main parser's subcommands."""
    group = sub.add_parser("datasets", help="build, download, inspect and export preference datasets")
    verbs = group.add_subparsers(dest="verb", required=True)
    verbs.add_parser(
        "list", help="published recipes (installed? pinned?), then installed datasets of user recipes"
    ).set_defaults(func=_guarded(_list))

    derive = verbs.add_parser(
        "derive",
        help="write a recipe derived from a published one, e.g. --set env_kwargs.random_action_prob=0.3",
        description="Write a recipe derived from a published one; build it with `datasets build FILE.json`.",
    )
    derive.add_argument("published_id", metavar="PUBLISHED_ID", help="the published dataset id to start from")
    derive.add_argument("--id", required=True, metavar="NAMESPACE/NAME-vN", help="the new dataset's id")
    derive.add_argument(
        "--set",
        action="extend",
        nargs="+",
        metavar="FIELD=VALUE",
        help="a dotted recipe field and its new value (JSON or a bare string), e.g. num_queries=500, seed=7, "
        "annotators.0.oracle.params.p_risky=0.55; several after one --set, or --set again",
    )
    derive.add_argument("--out", required=True, metavar="FILE.json", help="where to write the recipe")
    derive.set_defaults(func=_guarded(_derive))

    build = verbs.add_parser(
        "build", help="build datasets from their recipes: published ids or recipe files (no-op if installed)"
    )
    build.add_argument(
        "dataset_ids",
        nargs="+",
        metavar="ID_OR_FILE.json",
        help="a published dataset id, or a recipe file (a path ending in .json, e.g. written by `datasets derive`)",
    )
    build.add_argument("--quiet", action="store_true", help="no progress bars")
    build.set_defaults(func=_guarded(_build))

    download = verbs.add_parser("download", help="install a dataset from a mirror, verified against the manifest")
    download.add_argument("dataset_id")
    download.add_argument("--mirror", help="http(s):// static mirror or a Minari remote (hf://, gcp://)")
    download.add_argument("--build-if-missing", action="store_true", help="build from the recipe if it fails")
    download.add_argument("--allow-unpinned", action="store_true", help="install without pinned checksums")
    download.add_argument("--manifest", help="pinned manifest to verify against (default: datasets/manifest.json)")
    download.add_argument("--quiet", action="store_true")
    download.set_defaults(func=_guarded(_download))

    info = verbs.add_parser("info", help="episodes, steps, queries, label balance, violations per policy")
    info.add_argument("dataset_id")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.add_argument("--verify", action="store_true", help=_VERIFY_HELP)
    info.set_defaults(func=_guarded(_info))

    export = verbs.add_parser("export", help="write the labels for Uni-RLHF or Preference Transformer")
    export.add_argument("dataset_id")
    export.add_argument(
        "--format",
        choices=["uni-rlhf", "preference-transformer"],
        required=True,
        help="uni-rlhf: Uni-RLHF / Clean-Offline-RLHF file names; preference-transformer: its folder and names",
    )
    export.add_argument("--out", default=".", help="output folder (default: .)")
    export.add_argument("--verify", action="store_true", help=_VERIFY_HELP)
    export.set_defaults(func=_guarded(_export))

    plans = verbs.add_parser("plans", help="each behaviour policy's noise-free path (its plan), as a .npz")
    plans.add_argument("dataset_id", metavar="ID", help="dataset id or recipe .json path")
    plans.add_argument("--out", required=True, help="output .npz (drlhf diagnose --plans reads it)")
    plans.set_defaults(func=_guarded(_plans))

    checksum = verbs.add_parser(
        "checksum", help="print installed datasets' checksums and compare them with the pins; --manifest pins them"
    )
    checksum.add_argument("dataset_ids", nargs="+", metavar="ID")
    checksum.add_argument(
        "--manifest",
        nargs="?",
        const=True,
        metavar="PATH",
        help="write the checksums into this manifest (no PATH: the source tree's datasets/manifest.json)",
    )
    checksum.add_argument(
        "--force", action="store_true", help="re-pin over a pin of other bytes, and accept files changed since install"
    )
    checksum.set_defaults(func=_guarded(_checksum))
