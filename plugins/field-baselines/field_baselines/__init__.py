"""The field's preference-based offline RL baselines as ``drlhf bench`` methods, written against the public run
contract (:mod:`drlhf_algos.benchmark.api`) only.

- ``IQL-MR``: Implicit Q-Learning (Kostrikov et al., 2022) on the rewards of a Bradley-Terry MLP reward model,
  Uni-RLHF's "MR" baseline (:mod:`field_baselines.iql`).
- ``IQL-PT``: the same IQL on the rewards of the library's causal-transformer reward model (Preference
  Transformer's network without its preference attention), the model the paper's RLHF method uses.
- ``CPL``: Contrastive Preference Learning (Hejna et al., 2024), a policy fitted to the preferences directly, with
  no reward model and no RL (:mod:`field_baselines.cpl`).
- ``IPL``: Inverse Preference Learning (Hejna & Sadigh, 2023), IQL whose critic's implicit reward is fitted to the
  preferences, no reward model (:mod:`field_baselines.ipl`).
"""

from __future__ import annotations


def make_iql_mr():
    """The ``IQL-MR`` method (entry point of the ``drlhf_algos.methods`` group)."""
    from field_baselines.iql import IQLMR

    return IQLMR()


def make_iql_pt():
    """The ``IQL-PT`` method (entry point of the ``drlhf_algos.methods`` group)."""
    from field_baselines.iql import IQLMR

    return IQLMR(transformer=True)


def make_cpl():
    """The ``CPL`` method (entry point of the ``drlhf_algos.methods`` group)."""
    from field_baselines.cpl import CPL

    return CPL()


def make_ipl():
    """The ``IPL`` method (entry point of the ``drlhf_algos.methods`` group)."""
    from field_baselines.ipl import IPL

    return IPL()


__all__ = ["make_cpl", "make_iql_mr", "make_iql_pt", "make_ipl"]
