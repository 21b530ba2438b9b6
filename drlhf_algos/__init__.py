"""Risk-aware offline RLHF: preference data, reward learning, offline RL, evaluation and benchmark.

This package never imports ``risky_envs``: it consumes any dataset in the documented preference schema.
"""

__version__ = "0.1.0"
