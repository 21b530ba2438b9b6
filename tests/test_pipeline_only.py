"""Every study runs through the library's pipeline (``drlhf_algos.pipeline``): outside the two packages no script
builds an ``OfflineDataset`` from data by hand, imports a private name, patches a library attribute, or parses
config fields with a parser of its own; inside ``drlhf_algos`` only the pipeline (and the offline package itself)
builds the offline dataset."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("drlhf_algos", "risky_envs")
SYNTHETIC = {
    "bench/offline_update_rate.py": "times updates on random arrays of the benchmark's shapes, not on a dataset",
}


def _scripts() -> list[Path]:
    paths = [*ROOT.joinpath("bench").rglob("*.py"), *ROOT.joinpath("results").rglob("*.py")]
    return sorted(p for p in paths if "archive" not in p.relative_to(ROOT).parts)


def _builds_offline_dataset(tree: ast.AST) -> bool:
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
            if name == "OfflineDataset":
                return True
    return False


def _private_imports(tree: ast.AST) -> list[str]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PACKAGES:
            parts = node.module.split(".")
            found += [f"{node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
            found += [node.module] if any(p.startswith("_") for p in parts) else []
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] in PACKAGES and "._" in a.name]
    return found


def _library_names(tree: ast.AST) -> set[str]:
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in PACKAGES:
            names.update(a.asname or a.name for a in node.names)
        elif isinstance(node, ast.Import):
            names.update((a.asname or a.name).split(".")[0] for a in node.names if a.name.split(".")[0] in PACKAGES)
    return names


def _patches(tree: ast.AST) -> list[str]:
    """``Name.attr = ...`` (or ``setattr(Name, ...)``) where ``Name`` was imported from the packages."""
    library, found = _library_names(tree), []
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else []
        for target in targets:
            base = target
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(target, ast.Attribute) and isinstance(base, ast.Name) and base.id in library:
                found.append(ast.unparse(target))
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "setattr" and node.args:
            if isinstance(node.args[0], ast.Name) and node.args[0].id in library:
                found.append(ast.unparse(node))
    return found


def test_no_script_rebuilds_the_pipeline_or_reaches_into_the_library():
    problems = []
    for path in _scripts():
        rel = path.relative_to(ROOT).as_posix()
        tree = ast.parse(path.read_text(), filename=rel)
        if _builds_offline_dataset(tree) and rel not in SYNTHETIC:
            problems.append(f"{rel}: builds an OfflineDataset (use drlhf_algos.pipeline.offline_dataset)")
        problems += [f"{rel}: imports the private {name}" for name in _private_imports(tree)]
        problems += [f"{rel}: patches {target}" for target in _patches(tree)]
        if '"--set"' in path.read_text():
            problems.append(f"{rel}: a --set parser of its own (configs take --override a.b=v)")
    assert not problems, "\n".join(problems)


def test_inside_the_library_only_the_pipeline_builds_the_offline_dataset():
    builders = set()
    for path in ROOT.joinpath("drlhf_algos").rglob("*.py"):
        rel = path.relative_to(ROOT).as_posix()
        if not rel.startswith("drlhf_algos/offline/") and _builds_offline_dataset(ast.parse(path.read_text())):
            builders.add(rel)
    assert builders == {"drlhf_algos/pipeline.py"}


def test_the_checks_catch_what_they_forbid():
    tree = ast.parse(
        "from drlhf_algos.offline import OfflineDataset, CODAC\n"
        "from drlhf_algos.reward.distributional import _item_problem\n"
        "import drlhf_algos._atomic\n"
        "CODAC.actor_score = None\n"
        "OfflineDataset(1, 2, 3, 4)\n"
    )
    assert _builds_offline_dataset(tree)
    assert _private_imports(tree) == ["drlhf_algos.reward.distributional._item_problem", "drlhf_algos._atomic"]
    assert _patches(tree) == ["CODAC.actor_score"]
