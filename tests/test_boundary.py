"""The two packages meet only through data: check both directions of the boundary."""

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_import_risky_envs_pulls_in_no_heavy_modules():
    code = (
        "import sys, risky_envs, gymnasium as gym;"
        "bad = [m for m in ('torch', 'mujoco', 'drlhf_algos', 'minari') if m in sys.modules];"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"import risky_envs imported: {out.stdout.strip()}"


def test_risky_envs_registers_every_env_on_import():
    code = "import risky_envs, gymnasium as gym; print(all(i in gym.registry for i in risky_envs.ENV_IDS))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def _imported_modules(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_drlhf_algos_never_imports_risky_envs():
    offenders = [
        str(p.relative_to(ROOT)) for p in (ROOT / "drlhf_algos").rglob("*.py") if "risky_envs" in _imported_modules(p)
    ]
    assert offenders == []
