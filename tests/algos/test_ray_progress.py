"""Ray runs report progress per run: a line on the driver as each run finishes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from drlhf_algos.benchmark.api import RunOutcome, RunSpec
from drlhf_algos.benchmark.backends import _finished_line, describe_run, run_ray

HERE = Path(__file__).resolve().parent


class ConstantMethod:
    def run(self, spec, context):
        return RunOutcome([float(spec.seed)] * 3, [0.0] * 3)


def make_method():
    return ConstantMethod()


def test_finished_line_names_the_run_and_its_time():
    result = {"spec": {"method": "D-RLHF", "seed": 1, "dataset_id": "risky/x-v0", "preset": "quick"}, "wall_time_s": 2}
    assert _finished_line(3, 28, result) == "finished 3/28: D-RLHF seed 1 on risky/x-v0 (quick) in 2.0 s"
    assert describe_run(result["spec"]) == "D-RLHF seed 1 on risky/x-v0 (quick)"


def test_ray_prints_a_line_per_finished_run(tmp_path, monkeypatch, capsys):
    pytest.importorskip("ray")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    specs = [RunSpec("toy-v0", "toy/data-v0", f"{__name__}:make_method", s, preset="micro") for s in (0, 1)]
    results = list(run_ray(specs, str(tmp_path), n_workers=2, progress=True))
    err = capsys.readouterr().err
    assert len(results) == 2 and "finished 1/2: " in err and "finished 2/2: " in err
    assert all(describe_run(r["spec"]) in err for r in results)
