"""Packed runs (``runs.jsonl.xz``): the same records, tables and skip decisions as the folders they came from."""

from __future__ import annotations

import lzma

import numpy as np
import pytest

from drlhf_algos.benchmark import RunOutcome, RunSpec, run_sweep
from drlhf_algos.benchmark.execute import read_result, resolve
from drlhf_algos.benchmark.pack import main
from drlhf_algos.benchmark.packed import PACKED_FILE, packed_keys, read_packed
from drlhf_algos.benchmark.report import build_tables, format_csv, format_markdown
from drlhf_algos.benchmark.results import ResultsError, load_results, pack_results, unpack_results


class CountingMethod:
    """Metrics a function of the seed; counts its calls in the run's work folder; extras with nested lists."""

    def run(self, spec, context):
        context.workdir.mkdir(parents=True, exist_ok=True)
        calls = context.workdir / "calls"
        calls.write_text(str(int(calls.read_text()) + 1 if calls.exists() else 1))
        rng = np.random.default_rng(spec.seed)
        return RunOutcome(list(rng.normal(size=6)), list(rng.integers(0, 3, size=6).astype(float)))


def make_method():
    return CountingMethod()


METHOD = f"{__name__}:make_method"


def _specs(seeds):
    return [resolve(RunSpec("toy-v0", "toy/data-v0", METHOD, s, preset="micro"))[0] for s in seeds]


def _fields(record):
    return (record.method, record.seed, record.episode_rewards.tolist(), record.episode_violations.tolist())


@pytest.fixture
def swept(tmp_path):
    root = tmp_path / "runs"
    results = run_sweep(_specs((0, 1, 2)), str(root), progress=False)
    files = {r["key"]: (root / r["key"] / "result.json").read_bytes() for r in results}
    return root, results, files


def test_a_packed_folder_reads_as_the_folders_did_and_unpacks_to_the_same_bytes(swept):
    root, results, files = swept
    before = load_results(root)
    tables = format_markdown(build_tables(before)), format_csv(build_tables(before))
    path = pack_results(root)
    assert path == root / PACKED_FILE and not list(root.glob("*/result.json"))
    assert packed_keys(path) == sorted(files) and read_packed(path) == sorted(results, key=lambda r: r["key"])
    after = load_results(root)
    assert sorted(map(_fields, after)) == sorted(map(_fields, before))
    assert (format_markdown(build_tables(after)), format_csv(build_tables(after))) == tables
    assert str(after[0].path) == f"{root / PACKED_FILE}#{after[0].path.name.partition('#')[2]}"
    unpack_results(root)
    assert {k: (root / k / "result.json").read_bytes() for k in files} == files and not path.exists()


def test_packing_is_deterministic_and_compact(swept):
    root, _, files = swept
    first = pack_results(root, remove=False).read_bytes()
    (root / PACKED_FILE).unlink()
    assert pack_results(root, remove=False).read_bytes() == first
    lines = lzma.decompress(first).decode().splitlines()
    assert len(lines) == len(files) and all(line.startswith('{"episode_rewards":[') for line in lines)
    assert sum(map(len, files.values())) > 2 * len(first)


def test_the_sweep_skips_packed_runs_and_adds_new_ones_as_folders(swept):
    root, results, _ = swept
    pack_results(root)
    again = run_sweep(_specs((0, 1, 2, 3)), str(root), progress=False)
    assert again[:3] == results
    assert [(root / s.key() / "work" / "calls").read_text() for s in _specs((0, 1, 2, 3))] == ["1"] * 4
    new = _specs((3,))[0]
    assert (root / new.key() / "result.json").exists() and read_result(root, new) == again[3]
    assert sorted(r.seed for r in load_results(root)) == [0, 1, 2, 3]
    pack_results(root)  # a second pack takes the earlier one in
    assert len(read_packed(root / PACKED_FILE)) == 4 and not list(root.glob("*/result.json"))


def test_a_run_both_packed_and_in_a_folder_is_read_once_unless_they_differ(swept):
    root, _, files = swept
    pack_results(root, remove=False)
    assert len(load_results(root)) == len(files)
    assert pack_results(root, remove=False).read_bytes() == (root / PACKED_FILE).read_bytes()  # packs again
    key = sorted(files)[0]
    (root / key / "result.json").write_text(files[key].decode().replace('"wall_time_s": ', '"wall_time_s": 1'))
    with pytest.raises(ResultsError, match=rf"run {key} differs between .*{PACKED_FILE} and .*{key}/result.json"):
        load_results(root)


def test_a_damaged_pack_is_one_line_naming_the_file(swept, capsys):
    root, _, _ = swept
    pack_results(root)
    (root / PACKED_FILE).write_bytes(b"not xz")
    with pytest.raises(ResultsError, match=rf"{PACKED_FILE}: not an xz-compressed UTF-8 file"):
        load_results(root)
    (root / PACKED_FILE).write_bytes(lzma.compress(b'{"key": "a"}\n[1, 2]\n'))
    assert main([str(root)]) == 2
    assert capsys.readouterr().err.strip().endswith(f"{PACKED_FILE}: line 2 is not a JSON object")
