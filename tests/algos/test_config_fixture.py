"""The resolved config of every registered method at every preset, and the run key of every committed results/
run, are pinned by fixtures written before the config and pipeline moved: a refactor must leave them identical.

A change that means to alter configs or keys (a new key ingredient, a preset edit) rewrites the fixtures with
``python tests/algos/test_config_fixture.py`` and says so: the runs' specs stay, their keys and configs are redone."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from drlhf_algos.benchmark.api import RunSpec
from drlhf_algos.benchmark.execute import resolve_config
from drlhf_algos.benchmark.registry import REGISTRY
from drlhf_algos.cli import main

FIXTURES = Path(__file__).parent / "fixtures"
PRESET_NAMES = ("quick", "paper", "micro")
ADDED = {
    "offline.target_actor=False",
    "offline.score_order='min_then_mean'",
    "train.device='cpu'",
    "reward.device='cpu'",
    "reward.member.device='cpu'",
}
"""Fields added since the fixture was written (``drlhf_algos.config.added_field``), at their defaults: printed by
``drlhf methods --config`` but left out of the resolved plain form, so the run keys stay."""


def _load(name: str):
    return json.loads((FIXTURES / name).read_text())


@pytest.mark.parametrize("method", list(REGISTRY))
def test_resolved_configs_match_the_fixture_field_for_field(method):
    expected = _load("resolved_configs.json")[method]
    lines = _load("method_config_lines.json")[method]
    for preset in PRESET_NAMES:
        assert resolve_config(method, preset, {})[2] == expected[preset], (method, preset)
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            main(["methods", "--config", method, "--preset", preset])
        printed = out.getvalue().splitlines()
        assert [x for x in printed if x not in ADDED] == [x for x in lines[preset] if x not in ADDED], (method, preset)
        assert "offline.target_actor=False" in printed


def test_committed_run_keys_are_unchanged():
    runs = _load("run_keys.json")
    assert len(runs) > 400
    for run in runs:
        spec = run["spec"]
        _, _, plain = resolve_config(spec["method"], spec["preset"], spec["overrides"])
        assert RunSpec.from_dict({**spec, "config": plain}).key() == run["key"], (run["study"], spec)


def _rewrite_fixtures() -> None:
    configs = {m: {p: resolve_config(m, p, {})[2] for p in PRESET_NAMES} for m in REGISTRY}
    (FIXTURES / "resolved_configs.json").write_text(json.dumps(configs, indent=1, sort_keys=True) + "\n")
    lines = {}
    for method in REGISTRY:
        for preset in PRESET_NAMES:
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                main(["methods", "--config", method, "--preset", preset])
            lines.setdefault(method, {})[preset] = out.getvalue().splitlines()
    (FIXTURES / "method_config_lines.json").write_text(json.dumps(lines, indent=1, sort_keys=True) + "\n")
    runs = _load("run_keys.json")
    for run in runs:
        spec = run["spec"]
        plain = resolve_config(spec["method"], spec["preset"], spec["overrides"])[2]
        run["key"] = RunSpec.from_dict({**spec, "config": plain}).key()
    (FIXTURES / "run_keys.json").write_text(json.dumps(runs, sort_keys=True, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    _rewrite_fixtures()
