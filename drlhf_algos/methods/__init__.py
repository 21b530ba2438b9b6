"""The paper's seven methods by their paper names (Tables 1 and 2, Section 6), and two Oracle upper bounds.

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
Oracle            none: the dataset's true rewards             CQL on them
Oracle-CODAC      none: the dataset's true rewards             CODAC critic + expectation on them
================= =========================================== ============================================

The two Oracle methods are not the paper's: they read the dataset's privileged true rewards, which no
preference-based method may use, and give the upper bound and the check that the offline learner can learn each
task at all. They are registered but not in the default method list.

Choices where the paper is silent: RLHF (Tables 1, Gridworld/PointMaze) and CQL-HF (Table 2, Swimmer/Ant) are
the same composition under two names, so they share one definition here and give identical rows. E-RLHF adds
``k = +1`` standard deviations, as Liang et al. (2022) do (override with ``reward.std_coefficient``). CODAC-HF
uses CODAC's risk-averse CVaR_0.1 actor rather than a risk-neutral one, the stronger of CODAC's variants on
risky tasks.

The compositions and their budgets are :func:`method_config` (``drlhf_algos.methods.presets``); the harness finds
the methods through its registry (``drlhf_algos.benchmark.registry``), which names them in the order above.
"""

from drlhf_algos.methods.paper import PaperMethod
from drlhf_algos.methods.presets import method_config
from drlhf_algos.pipeline import EvaluationBudget, MethodConfig
from drlhf_algos.reward import OnlineRewardFn

__all__ = ["EvaluationBudget", "MethodConfig", "OnlineRewardFn", "PaperMethod", "method_config"]
