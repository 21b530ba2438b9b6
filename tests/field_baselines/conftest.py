"""The field-baselines plug-in, importable from its source folder (CI also installs it: ``.ci/run``)."""

from __future__ import annotations

import sys
from pathlib import Path

PLUGIN = Path(__file__).resolve().parents[2] / "plugins" / "field-baselines"
if str(PLUGIN) not in sys.path:
    sys.path.insert(0, str(PLUGIN))
