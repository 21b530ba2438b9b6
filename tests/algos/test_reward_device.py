"""The reward models' ``device`` setting: checked, left out of the run keys at its default, refused in one line for
CUDA without a device, and on a CPU-only machine ``auto`` fits exactly what ``cpu`` fits."""

import dataclasses

import pytest
import torch

from drlhf_algos.config import to_plain
from drlhf_algos.preferences.synthetic import synthetic_preferences
from drlhf_algos.reward import (
    BetaPriorConfig,
    BradleyTerryConfig,
    DistributionalConfig,
    EnsembleConfig,
    TransformerConfig,
    fit_reward_model,
    fit_reward_population,
)

torch.set_num_threads(1)
CUDA = torch.cuda.is_available()
TINY_TF = TransformerConfig(d_model=16, num_heads=2, num_layers=1, feedforward_dim=32, dropout=0.0, max_length=16)
STEPS = {"steps": 8, "batch_size": 8, "learning_rate": 3e-3}
CONFIGS = [
    BradleyTerryConfig(network=TINY_TF, **STEPS),
    EnsembleConfig(member=BradleyTerryConfig(network=TINY_TF, **STEPS), num_members=2),
    DistributionalConfig(
        network=TINY_TF, beta_prior=BetaPriorConfig(network=TINY_TF, **STEPS), **STEPS, refine_every=4, loss="crps"
    ),
]


def _on(config, device: str):
    if isinstance(config, EnsembleConfig):
        return dataclasses.replace(config, member=dataclasses.replace(config.member, device=device))
    return dataclasses.replace(config, device=device)


@pytest.fixture(scope="module")
def data():
    return synthetic_preferences(num_episodes=12, episode_length=11, segment_length=4, num_pairs=60, seed=5)


def test_device_setting_is_checked_and_keeps_the_keys():
    with pytest.raises(ValueError, match=r"reward.device must be one of \['auto', 'cpu', 'cuda'\], got 'gpu'"):
        BradleyTerryConfig(device="gpu")
    with pytest.raises(ValueError, match=r"reward.device must be one of"):
        DistributionalConfig(device="gpu")
    assert "device" not in to_plain(BradleyTerryConfig()) and "device" not in to_plain(DistributionalConfig())
    assert to_plain(BradleyTerryConfig(device="auto"))["device"] == "auto"


@pytest.mark.skipif(CUDA, reason="checks the refusal where torch sees no CUDA device")
@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: type(c).__name__)
def test_cuda_without_a_device_is_refused_in_one_line(config, data):
    for fit in (lambda c: fit_reward_model(data, c, 0), lambda c: fit_reward_population(data, c, [0, 1])):
        with pytest.raises(ValueError, match=r"^reward(\.member)?\.device is 'cuda' but torch sees no CUDA device"):
            fit(_on(config, "cuda"))


@pytest.mark.skipif(CUDA, reason="auto means the CPU only where there is no CUDA device")
@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: type(c).__name__)
def test_auto_on_a_cpu_machine_fits_exactly_what_cpu_fits(config, data):
    for fit in (lambda c: [fit_reward_model(data, c, 3)], lambda c: fit_reward_population(data, c, [3, 4])):
        cpu, auto = fit(config), fit(_on(config, "auto"))
        for a, b in zip(cpu, auto, strict=True):
            assert a.losses == b.losses
            for (name, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
                assert torch.equal(x, y), name
                assert y.device.type == "cpu"
