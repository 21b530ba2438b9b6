"""The resolved config of every registered method at every preset, and the run key of every committed results/
run, are pinned by fixtures written before the config and pipeline moved: a refactor must leave them identical."""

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
ADDED = {"offline.target_actor=False", "offline.score_order='min_then_mean'"}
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
        assert [line for line in printed if line not in ADDED] == lines[preset], (method, preset)
        assert "offline.target_actor=False" in printed


def test_committed_run_keys_are_unchanged():
    runs = _load("run_keys.json")
    assert len(runs) > 400
    for run in runs:
        spec = run["spec"]
        _, _, plain = resolve_config(spec["method"], spec["preset"], spec["overrides"])
        assert RunSpec.from_dict({**spec, "config": plain}).key() == run["key"], (run["study"], spec)
