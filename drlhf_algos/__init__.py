"""Risk-aware offline RLHF: preference data, reward learning, offline RL, evaluation and benchmark.

This package never imports ``risky_envs``: it consumes any dataset in the documented preference schema.
The top level exports the pipeline's main entry points (``run_pipeline`` runs them all, :mod:`drlhf_algos.pipeline`
has each stage); each subpackage documents the rest. The benchmark's run
contract (what a third-party method implements) is :mod:`drlhf_algos.benchmark.api`.
"""

from drlhf_algos.dataset_env import dataset_env
from drlhf_algos.evaluation import evaluate
from drlhf_algos.offline import learned_policy, load_policy, make_learner, train
from drlhf_algos.pipeline import run_pipeline
from drlhf_algos.preferences import PreferenceData, from_minari, from_npz, from_uni_rlhf
from drlhf_algos.reward import fit_reward_model, load_model, map_log_strengths, relabel, save_model

__version__ = "0.1.0"

__all__ = [
    "PreferenceData",
    "dataset_env",
    "evaluate",
    "fit_reward_model",
    "from_minari",
    "from_npz",
    "from_uni_rlhf",
    "learned_policy",
    "load_model",
    "load_policy",
    "make_learner",
    "map_log_strengths",
    "relabel",
    "run_pipeline",
    "save_model",
    "train",
]
