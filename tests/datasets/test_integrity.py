"""Installed files are checked against the checksums recorded at install: corrupted bytes are refused, naming the
file; a relabelled table is new content; pins are not overwritten silently."""

from __future__ import annotations

import hashlib
import json
import os

from risky_envs.cli import main
from risky_envs.datasets import integrity

TINY = "toy/chain-tiny-v0"


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["datasets", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def flip_bytes(path, count: int = 200, keep_mtime: bool = False) -> None:
    """Invert ``count`` bytes in the middle of ``path`` (where HDF5 keeps its chunks of episode arrays)."""
    stat = path.stat()
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + count] = bytes(b ^ 0xFF for b in data[middle : middle + count])
    path.write_bytes(bytes(data))
    if keep_mtime:
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))


def relabel(folder, change=lambda row: [*row[:5], repr(1.0 - float(row[5])), row[6]]) -> None:
    """Rewrite the preference table row by row and update ``preference_sha256``, as a careful user would."""
    table = folder / "data" / "preferences.csv"
    header, *rows = table.read_text().splitlines()
    text = "\n".join([header, *(",".join(change(r.split(","))) for r in rows)]) + "\n"
    table.write_text(text)
    meta_path = folder / "data" / "metadata.json"
    metadata = json.loads(meta_path.read_text())
    metadata["preference_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    meta_path.write_text(json.dumps(metadata))


def test_an_install_records_its_checksums_outside_the_pinned_files(built):
    record = json.loads((built / integrity.RECORD_FILE).read_text())
    assert set(record["files"]) == {"data/main_data.hdf5", "data/metadata.json", "data/preferences.csv"}
    from risky_envs.datasets import manifest

    assert integrity.RECORD_FILE not in str(manifest.file_checksums(built))


def test_flipped_hdf5_bytes_are_refused_naming_the_file(built, capsys):
    assert run(capsys, "info", TINY)[0] == 0
    flip_bytes(built / "data" / "main_data.hdf5")
    code, out, err = run(capsys, "info", TINY)
    assert code == 1 and out == "" and len(err.splitlines()) == 1
    assert "main_data.hdf5" in err and "does not match the checksum" in err and f"datasets build {TINY}" in err


def test_a_change_that_keeps_size_and_mtime_is_found_by_verify(built, capsys):
    flip_bytes(built / "data" / "main_data.hdf5", keep_mtime=True)
    code, _, err = run(capsys, "export", TINY, "--format", "uni-rlhf", "--out", str(built.parent / "x"), "--verify")
    assert code == 1 and "main_data.hdf5" in err


def test_a_relabelled_table_is_new_content_not_corruption(built):
    before = integrity.content_digest(integrity.verify(built, TINY))
    relabel(built)
    after = integrity.content_digest(integrity.verify(built, TINY))
    assert after != before
    assert integrity.content_digest(integrity.verify(built, TINY, full=True)) == after  # the record was updated


def test_info_refuses_a_table_that_from_minari_refuses(built, capsys):
    relabel(built, lambda row: [row[0], "99", *row[2:]])  # segment 1 starts past the end of its episode
    code, _, err = run(capsys, "info", TINY)
    assert code == 1 and "row 0 column start_1: start 99" in err and "preferences.csv" in err


def test_checksum_writes_a_manifest_only_with_manifest_and_never_over_other_bytes(built, capsys, tmp_path):
    from risky_envs.datasets.downloader import pinned_manifest_path

    source_tree = pinned_manifest_path().read_bytes()
    code, out, _ = run(capsys, "checksum", TINY)
    assert code == 0 and "--manifest to pin" in out and pinned_manifest_path().read_bytes() == source_tree
    pins = tmp_path / "manifest.json"
    assert run(capsys, "checksum", TINY, "--manifest", str(pins))[0] == 0
    relabel(built)
    code, out, _ = run(capsys, "checksum", TINY, "--manifest")  # no path: the source tree's, whose pin differs
    assert code == 1 and pinned_manifest_path().read_bytes() == source_tree
    code, out, _ = run(capsys, "checksum", TINY)
    assert code == 0 and "(differs in" in out and pinned_manifest_path().read_bytes() == source_tree
    code, _, err = run(capsys, "checksum", TINY, "--manifest", str(pins))
    assert code == 1 and "data/preferences.csv" in err and "--force" in err
    assert run(capsys, "checksum", TINY, "--manifest", str(pins), "--force")[0] == 0
    entry = json.loads(pins.read_text())["datasets"][TINY]
    assert (
        entry["files"]["data/preferences.csv"]["sha256"]
        == json.loads((built / "data" / "metadata.json").read_text())["preference_sha256"]
    )


def test_checksum_refuses_to_pin_a_corrupted_install(built, capsys, tmp_path):
    flip_bytes(built / "data" / "main_data.hdf5")
    code, _, err = run(capsys, "checksum", TINY, "--manifest", str(tmp_path / "m.json"))
    assert code == 1 and "main_data.hdf5" in err and not (tmp_path / "m.json").exists()


def test_a_concurrent_writer_s_temporary_record_is_not_a_dataset_file(built):
    """Workers check one dataset at once; one's half-written record must not enter another's list of files."""
    (built / f".{integrity.RECORD_FILE}.123.abcd.tmp").write_text("{")
    assert ".tmp" not in " ".join(integrity.verify(built, TINY, full=True))
    from drlhf_algos.preferences.integrity import verify_folder

    assert verify_folder(built, TINY) == integrity.content_digest(integrity.verify(built, TINY))  # one digest
