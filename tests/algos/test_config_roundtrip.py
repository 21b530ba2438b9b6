"""A resolved config goes both ways: ``to_plain`` and ``from_plain`` are inverses on every method x preset, and a
spec that carries its config runs with that config without being resolved again."""

from __future__ import annotations

import dataclasses

import pytest

from drlhf_algos.benchmark import RunSpec
from drlhf_algos.benchmark.execute import resolve
from drlhf_algos.benchmark.registry import REGISTRY
from drlhf_algos.config import PRESETS, from_plain, to_plain
from drlhf_algos.methods import presets
from drlhf_algos.methods.presets import MethodConfig, method_config
from drlhf_algos.offline import CQLConfig


@pytest.mark.parametrize("method", list(REGISTRY))
def test_from_plain_inverts_to_plain_for_every_preset(method):
    for preset in PRESETS:
        tree = method_config(method, preset)
        back = from_plain(MethodConfig, to_plain(tree))
        assert back == tree and type(back.offline) is type(tree.offline)
        assert isinstance(back.offline.hidden, tuple)  # JSON lists come back as the tuples they were


def test_from_plain_names_an_unknown_field_and_class():
    plain = to_plain(method_config("RLHF", "micro"))
    with pytest.raises(ValueError, match=r"config.offline: CQLConfig has no field\(s\) \['hiden'\]"):
        from_plain(MethodConfig, {**plain, "offline": {**plain["offline"], "hiden": [8]}})
    with pytest.raises(ValueError, match=r"config: stored as a MethodConfig, read as a CQLConfig"):
        from_plain(CQLConfig, plain)
    with pytest.raises(ValueError, match=r"config.offline: class 'SACConfig' is not one of \['CODACConfig', 'CQL"):
        from_plain(MethodConfig, {**plain, "offline": {**plain["offline"], "class": "SACConfig"}})


def test_every_preset_table_covers_the_preset_names():
    for table in (presets.TRAIN, presets.EVALUATION, presets.BRADLEY_TERRY, presets.DISTRIBUTIONAL):
        assert set(table) == set(PRESETS)
    with pytest.raises(ValueError, match=r"preset must be one of \['quick', 'paper', 'micro'\], got 'fast'"):
        method_config("RLHF", "fast")


def test_a_spec_carrying_its_config_is_not_resolved_again():
    tree = method_config("RLHF", "micro")
    tree = dataclasses.replace(tree, offline=dataclasses.replace(tree.offline, hidden=(8, 8)))
    spec = RunSpec("RiskyGridworld-v0", "risky/x-v0", "RLHF", 0, "micro").with_config(tree)
    assert spec.config_tree(MethodConfig) == tree
    # through a worker process (a dict): the carried tree, not the preset's, which a second resolution would give
    resolved, _, again = resolve(spec.to_dict())
    assert again == tree and again != method_config("RLHF", "micro") and resolved.key() == spec.key()
    assert isinstance(again.offline, CQLConfig)
