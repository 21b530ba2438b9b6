"""The paper's seven methods by their paper names (Tables 1 and 2, Section 6).

================= =========================================== ============================================
method            reward model (drlhf_algos.reward)            offline learner (drlhf_algos.offline)
================= =========================================== ============================================
RLHF              Bradley-Terry MLE, causal transformer       CQL on the mean reward
E-RLHF            5-member BT ensemble, mean + 1 * std        CQL on that reward
CQL-HF            Bradley-Terry MLE, causal transformer       CQL on the mean reward
CODAC-HF          Bradley-Terry MLE, causal transformer       CODAC, CVaR_0.1-distorted actor (CODAC's own)
D-RLHF            Beta prior + MAP + distributional model     CODAC critic + static CVaR_0.1, fresh samples
D-RLHF-Uniform    alpha = beta = 1 + MAP + distributional      CODAC critic + static CVaR_0.1, fresh samples
D-RLHF-Neutral    Beta prior + MAP + distributional model     CODAC critic + expectation, fresh samples
================= =========================================== ============================================

Choices where the paper is silent: RLHF (Tables 1, Gridworld/PointMaze) and CQL-HF (Table 2, Swimmer/Ant) are
the same composition under two names, so they share one definition here and give identical rows. E-RLHF adds
``k = +1`` standard deviations, as Liang et al. (2022) do (override with ``reward.std_coefficient``). CODAC-HF
uses CODAC's risk-averse CVaR_0.1 actor rather than a risk-neutral one, the stronger of CODAC's variants on
risky tasks.
"""

from drlhf_algos.methods.paper import PaperMethod

PAPER_METHODS: dict[str, PaperMethod] = {
    "RLHF": PaperMethod("rlhf", "cql"),
    "E-RLHF": PaperMethod("e_rlhf", "cql", reward_overrides=(("std_coefficient", 1.0),)),
    "CQL-HF": PaperMethod("rlhf", "cql"),
    "CODAC-HF": PaperMethod("rlhf", "codac", objective="cvar"),
    "D-RLHF": PaperMethod("d_rlhf", "codac", objective="static_cvar", sample_rewards=True),
    "D-RLHF-Uniform": PaperMethod("d_rlhf_uniform", "codac", objective="static_cvar", sample_rewards=True),
    "D-RLHF-Neutral": PaperMethod("d_rlhf", "codac", objective="expectation", sample_rewards=True),
}

__all__ = ["PAPER_METHODS", "PaperMethod"]
