"""The harness around methods: spec keys, resumable sweeps, backends, method discovery."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from drlhf_algos.benchmark import RunOutcome, RunSpec, resolve_method, run_sweep
from drlhf_algos.benchmark.execute import read_result, resolve

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class NoiseConfig:
    sleep: float = 0.0
    """Seconds to sleep before returning."""


class SeededNoiseMethod:
    """A third-party method that lives only in this test module: metrics are a function of the seed."""

    def config(self, preset):
        return NoiseConfig()

    def run(self, spec, context):
        context.workdir.mkdir(parents=True, exist_ok=True)
        calls = context.workdir / "calls"
        calls.write_text(str(int(calls.read_text()) + 1 if calls.exists() else 1))
        time.sleep(context.config.sleep)
        rng = np.random.default_rng(spec.seed)
        return RunOutcome(list(rng.normal(size=5)), list(rng.integers(0, 3, size=5).astype(float)))


def make_method():
    return SeededNoiseMethod()


METHOD = f"{__name__}:make_method"


def _specs(method=METHOD, seeds=(0, 1), **kw):
    """Specs with their config resolved (their keys name the results folders)."""
    return [resolve(RunSpec("toy-v0", "toy/data-v0", method, s, preset="micro", **kw))[0] for s in seeds]


def test_spec_key_is_canonical_and_sensitive():
    a = RunSpec("e", "d", "m", 0, overrides=(("b", 1), ("a", 2)), config={"x": {"b": 1, "a": 2}})
    b = RunSpec("e", "d", "m", 0, overrides=(("a", 2), ("b", 1)), config={"x": {"a": 2, "b": 1}})
    assert a.key() == b.key() and RunSpec.from_dict(a.to_dict()) == a
    assert a.key() != RunSpec("e", "d", "m", 1, overrides=a.overrides, config=a.config).key()
    assert a.key() != RunSpec("e", "d", "m", 0, overrides=a.overrides, config={"x": {"a": 2, "b": 3}}).key()


def test_bad_preset_and_method_name_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"preset must be one of \['quick', 'paper', 'micro'\]"):
        RunSpec("e", "d", "m", 0, preset="huge")
    with pytest.raises(ValueError, match="unknown method 'NOPE'; valid:"):
        resolve_method("NOPE")
    with pytest.raises(ValueError, match="cannot load method factory"):
        resolve_method("no_such_module:make")


def test_sweep_writes_results_and_skips_finished_runs(tmp_path):
    results = run_sweep(_specs(), str(tmp_path), progress=False)
    assert [r["spec"]["seed"] for r in results] == [0, 1]
    assert results[0]["episode_rewards"] == list(np.random.default_rng(0).normal(size=5))
    assert {"numpy", "python"} <= set(results[0]["versions"])
    again = run_sweep(_specs(), str(tmp_path), progress=False)
    assert again == results
    calls = [(tmp_path / s.key() / "work" / "calls").read_text() for s in _specs()]
    assert calls == ["1", "1"]


def test_local_worker_processes_give_the_same_metrics_as_in_process(tmp_path):
    serial = run_sweep(_specs(seeds=(0, 1, 2)), str(tmp_path / "a"), n_workers=1, progress=False)
    parallel = run_sweep(_specs(seeds=(0, 1, 2)), str(tmp_path / "b"), n_workers=2, progress=False)
    strip = [{k: r[k] for k in ("key", "episode_rewards", "episode_violations")} for r in serial]
    assert strip == [{k: r[k] for k in ("key", "episode_rewards", "episode_violations")} for r in parallel]


def test_killed_sweep_resumes_without_redoing_finished_runs(tmp_path):
    specs = [RunSpec("toy-v0", "toy/data-v0", METHOD, 0, preset="micro")] + _specs(
        seeds=(1,), overrides=(("sleep", 60),)
    )
    script = textwrap.dedent(
        f"""
        import sys; sys.path.insert(0, {str(HERE)!r})
        from drlhf_algos.benchmark import RunSpec, run_sweep
        specs = [RunSpec.from_dict(d) for d in {[s.to_dict() for s in specs]!r}]
        run_sweep(specs, {str(tmp_path)!r}, progress=False)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.monotonic() + 60
    specs = [resolve(s)[0] for s in specs]
    while read_result(tmp_path, specs[0]) is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert read_result(tmp_path, specs[0]) is not None and read_result(tmp_path, specs[1]) is None
    quick = [specs[0], *_specs(seeds=(1,))]  # same second cell, minus the sleep
    run_sweep(quick, str(tmp_path), progress=False)
    assert (tmp_path / specs[0].key() / "work" / "calls").read_text() == "1"


def test_entry_point_method_is_found_by_name(tmp_path, monkeypatch):
    dist = tmp_path / "thirdparty_rlhf-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-rlhf\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[drlhf_algos.methods]\nMY-RLHF = {METHOD}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    results = run_sweep(_specs(method="MY-RLHF", seeds=(3,)), str(tmp_path / "runs"), progress=False)
    assert results[0]["episode_rewards"] == list(np.random.default_rng(3).normal(size=5))


def test_ray_backend_gives_identical_metrics(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    local = run_sweep(_specs(), str(tmp_path / "local"), progress=False)
    remote = run_sweep(_specs(), str(tmp_path / "ray"), backend="ray", n_workers=2, progress=False)
    assert not ray.is_initialized()
    for a, b in zip(local, remote, strict=True):
        assert (a["key"], a["episode_rewards"], a["episode_violations"]) == (
            b["key"],
            b["episode_rewards"],
            b["episode_violations"],
        )
    assert json.loads((tmp_path / "ray" / local[0]["key"] / "result.json").read_text())["key"] == local[0]["key"]
