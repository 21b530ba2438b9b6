"""Reward-model training draws a progress bar (steps, loss) only when asked, and it changes nothing else."""

from __future__ import annotations

import io

import pytest
import torch
from tqdm import tqdm

from drlhf_algos.reward import _training
from drlhf_algos.reward._training import progress_bars, run_steps


@pytest.fixture
def shown(monkeypatch) -> io.StringIO:
    """Bars drawn into a buffer at every update and kept on close, so what they showed can be read back."""
    out = io.StringIO()
    monkeypatch.setattr(
        _training, "_bar", lambda steps, desc: tqdm(total=steps, desc=desc, file=out, mininterval=0, leave=True)
    )
    return out


def _fit(**kwargs) -> list[float]:
    w = torch.nn.Parameter(torch.tensor([3.0]))
    return run_steps([w], lambda step: ((w - 1.0) ** 2).sum(), 20, 0.1, **kwargs)


def test_no_bar_by_default(shown, capsys):
    _fit()
    assert shown.getvalue() == "" and capsys.readouterr().err == ""


def test_bar_shows_steps_and_loss_and_leaves_the_losses_unchanged(shown):
    quiet = _fit()
    losses = _fit(progress=True)
    text = shown.getvalue()
    assert "reward model steps" in text and "20/20" in text
    assert f"loss={losses[-1]:.4g}" in text.rsplit("\r", 1)[-1]  # the last loss, on the final line
    assert losses == quiet


def test_progress_bars_context_turns_bars_on_for_the_block_only(shown):
    with progress_bars():
        _fit()
        _fit(progress=False)
    assert shown.getvalue().count(" 0/20") == 1  # one bar started
    _fit()
    assert shown.getvalue().count(" 0/20") == 1  # one bar started


def test_the_default_bar_writes_to_stderr(capsys):
    _fit(progress=True)
    assert "reward model steps" in capsys.readouterr().err
