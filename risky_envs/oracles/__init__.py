"""Simulated annotators that label pairs of trajectory segments.

- :class:`PolicyPreferenceOracle`: Gridworld / PointMaze rule of the paper (risky beats risk-averse w.p. 0.6).
- :class:`ReturnThresholdOracle`: Swimmer / Ant rule (higher return by > t wins, else more risky steps).
- :class:`BPrefTeacher` / :func:`bpref_teacher`: B-Pref's irrational teacher around any oracle.
- :class:`Crowd`: several annotators mixed in given proportions; the annotator id goes with each label.
"""

from risky_envs.oracles.base import Oracle, Segment
from risky_envs.oracles.bpref import PRESETS, BPrefTeacher, bpref_teacher
from risky_envs.oracles.crowd import Annotator, Crowd
from risky_envs.oracles.policy_preference import PolicyPreferenceOracle
from risky_envs.oracles.return_threshold import ReturnThresholdOracle

__all__ = [
    "PRESETS",
    "Annotator",
    "BPrefTeacher",
    "Crowd",
    "Oracle",
    "PolicyPreferenceOracle",
    "ReturnThresholdOracle",
    "Segment",
    "bpref_teacher",
]
