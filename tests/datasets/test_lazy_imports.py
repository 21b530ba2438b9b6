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


def test_top_level_names_are_the_functions_even_after_their_modules_load():
    import risky_envs.datasets
    import risky_envs.datasets.builder
    import risky_envs.datasets.downloader
    from risky_envs.datasets import build, download, export_uni_rlhf, load_preference_dataset

    assert all(callable(f) and not hasattr(f, "__path__") for f in (build, download, export_uni_rlhf))
    assert build is risky_envs.datasets.builder.build and load_preference_dataset.__name__ == "load_preference_dataset"
