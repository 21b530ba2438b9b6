"""The dataset layer stays cheap to import: Minari, h5py and tqdm load only when a verb runs."""

import subprocess
import sys


def test_importing_the_dataset_api_and_cli_pulls_in_nothing_heavy():
    code = (
        "import sys, risky_envs.datasets, risky_envs.oracles, risky_envs.cli;"
        "risky_envs.cli.build_parser();"
        "print(','.join(m for m in ('minari', 'h5py', 'tqdm', 'torch', 'mujoco') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
