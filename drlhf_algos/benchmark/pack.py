"""``python -m drlhf_algos.benchmark.pack FOLDER...``: pack each results folder's runs into ``runs.jsonl.xz``
(:func:`~drlhf_algos.benchmark.results.pack_results`); ``--unpack`` writes them back as ``<key>/result.json``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drlhf_algos.benchmark.packed import PACKED_FILE, packed_keys
from drlhf_algos.benchmark.results import ResultsError, pack_results, unpack_results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drlhf_algos.benchmark.pack", description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="results folders, as drlhf bench --results writes them")
    parser.add_argument("--unpack", action="store_true", help=f"write the runs of {PACKED_FILE} back as folders")
    parser.add_argument("--keep", action="store_true", help="when packing, keep the result.json files")
    args = parser.parse_args(argv)
    try:
        for folder in args.folders:
            if args.unpack:
                print(f"{folder}: {len(unpack_results(folder))} runs unpacked")
            else:
                path = pack_results(folder, remove=not args.keep)
                print(f"{path}: {len(packed_keys(path))} runs, {path.stat().st_size / 1e6:.2f} MB")
    except ResultsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
