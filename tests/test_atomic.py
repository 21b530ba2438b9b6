"""Each package's one atomic-write helper: files under the user's umask, old or new content after a failure."""

from __future__ import annotations

import os
import stat

import pytest

from drlhf_algos import _atomic as algos_atomic
from risky_envs import _atomic as envs_atomic


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("helper", [algos_atomic, envs_atomic], ids=["drlhf_algos", "risky_envs"])
def test_files_follow_the_umask_and_a_failed_write_keeps_the_old_file(helper, tmp_path):
    old_umask = os.umask(0o022)
    try:
        target = tmp_path / "sub" / "file.txt"
        helper.write_text_atomic(target, "old\n")
        assert target.read_text() == "old\n" and _mode(target) == 0o644
        with pytest.raises(RuntimeError, match="crash"), helper.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash")
        assert target.read_text() == "old\n" and sorted(p.name for p in target.parent.iterdir()) == ["file.txt"]
    finally:
        os.umask(old_umask)


def test_saved_models_policies_and_npz_files_are_not_private(tmp_path):
    """mkstemp's 0600 used to leak into saved reward models and .npz files."""
    torch = pytest.importorskip("torch")
    from drlhf_algos.preferences import save_npz
    from drlhf_algos.preferences.synthetic import synthetic_preferences
    from drlhf_algos.reward import BradleyTerryConfig, MLPConfig, fit_bradley_terry, save_model

    torch.set_num_threads(1)
    old_umask = os.umask(0o022)
    try:
        data = synthetic_preferences(num_episodes=4, episode_length=4, segment_length=2, num_pairs=6, seed=0)
        save_npz(data, tmp_path / "data.npz")
        save_model(fit_bradley_terry(data, BradleyTerryConfig(network=MLPConfig(4, 1), steps=1)), tmp_path / "m.pt")
        assert _mode(tmp_path / "data.npz") == _mode(tmp_path / "m.pt") == 0o644
    finally:
        os.umask(old_umask)
