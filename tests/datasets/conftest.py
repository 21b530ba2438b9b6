"""Fixtures for the dataset tests: Minari and the recipes point at temporary / fixture folders."""

from __future__ import annotations

import functools
import http.server
import os
import sys
import threading
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
FIXTURES = HERE / "fixtures"
TINY = "toy/chain-tiny-v0"

sys.path.insert(0, str(HERE))  # toy_chain, for gym.make("toy_chain:...") here and in subprocesses
import toy_chain  # noqa: E402,F401  (registers the test-only env and its policies)


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch) -> Path:
    """A fresh Minari datasets root per test; recipes from ``fixtures/``."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    monkeypatch.setenv("RISKY_ENVS_RECIPES", str(FIXTURES))
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(HERE), str(HERE.parents[1]), os.environ.get("PYTHONPATH", "")])
    )
    return root


@pytest.fixture
def built(minari_root) -> Path:
    """The tiny toy dataset, built into the test's root."""
    from risky_envs.datasets.builder import build

    return build(TINY)


@pytest.fixture
def http_mirror(tmp_path):
    """Serve a folder over HTTP on 127.0.0.1 in a thread; yields (folder, base URL)."""
    folder = tmp_path / "mirror"
    folder.mkdir()

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(folder)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield folder, f"http://127.0.0.1:{server.server_port}"
    finally:
        server.shutdown()
        server.server_close()
