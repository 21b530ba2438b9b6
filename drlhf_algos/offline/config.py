"""Frozen configs of the offline learners and the training loop.

The defaults follow the paper's Appendix B, which keeps CODAC's defaults (Ma et al. 2021): twin critics 3x256 with
LayerNorm, 32 quantiles, IQN cosine embedding 64, critic lr 3e-4, actor lr 3e-5, tau 5e-3, gamma 0.99, the
conservative penalty with 10 sampled actions and weight 10, Lagrange threshold 10, batch 256, 500 epochs of
1000 updates. The paper methods' presets (``quick``, ``paper``, ``micro``) are in
:mod:`drlhf_algos.methods.presets`.

Entropy, per learner: CODAC's defaults (and the ``paper`` preset) fix the temperature at 0.2 and back
``-alpha log pi`` up, as CODAC's risky-navigation runs do (``--entropy false``: fixed alpha 0.2, the backup always
on); CQL tunes alpha towards ``-act_dim`` and does not back it up, as CORL's ``cql.py`` does, and so does CODAC at
the ``quick`` preset (with CQL's critic, no LayerNorm; see ``CODACConfig.layer_norm``). A tuned alpha starts at
1.0 and Adam moves log alpha by about ``alpha_lr`` per update, so over a quick budget it stays above 0.5: with a
backup that outweighs rewards of order 1 per step (the normalised learned rewards), without one it only keeps the
actor stochastic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from drlhf_algos._device import DEVICES, check_device, resolve_device  # noqa: F401 (re-exported)
from drlhf_algos.config import added_field

Objective = Literal["expectation", "cvar", "static_cvar"]


@dataclass(frozen=True)
class CQLConfig:
    """Conservative Q-learning (Kumar et al. 2020): SAC-based for continuous actions, Q-learning for discrete."""

    hidden: tuple[int, ...] = (256, 256, 256)
    """Hidden layer widths of critics and actor."""
    n_critics: int = 2
    """Critic ensemble size; targets use the minimum over members (2 = clipped double Q)."""
    layer_norm: bool = False
    """LayerNorm after each hidden layer of the critics."""
    gamma: float = 0.99
    """Discount factor."""
    tau: float = 5e-3
    """Polyak rate of the target critics."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critics."""
    actor_lr: float = 3e-5
    """Adam learning rate of the actor (continuous actions only)."""
    cql_weight: float = 10.0
    """Weight of the conservative penalty (Eq. 11's lambda); with ``lagrange`` it multiplies the multiplier."""
    n_sampled_actions: int = 10
    """Actions sampled per state and per source (uniform, policy at s, policy at s') for the logsumexp."""
    temperature: float = 1.0
    """Temperature of the logsumexp in the penalty."""
    lagrange: bool = False
    """Tune a multiplier on the penalty by dual descent so that the penalty approaches ``lagrange_threshold``."""
    lagrange_threshold: float = 10.0
    """Target value of the weighted penalty ``cql_weight * gap`` for the Lagrange variant (CQL's and CODAC's
    ``target_action_gap``)."""
    lagrange_max: float = 100.0
    """Upper bound of the multiplier (projected after every dual step, so it can come back down)."""
    lagrange_lr: float = 3e-4
    """Adam learning rate of the log-multiplier."""
    entropy_alpha: float | None = None
    """SAC's entropy temperature alpha (continuous actions only): a fixed value, or None to tune it towards the
    target entropy ``-act_dim`` from 1.0 (CORL's CQL). CQL does not back the entropy up, so alpha only keeps its
    actor stochastic; tuned is CORL's default and kept for CQL."""
    alpha_lr: float = 3e-4
    """Adam learning rate of SAC's log entropy temperature when ``entropy_alpha`` is None."""
    backup_entropy: bool = False
    """Subtract ``alpha * log pi(a'|s')`` in the TD target (SAC-style soft backup)."""
    compile: bool = False
    """Run the update's loss computations (forward and backward) under ``torch.compile``: fewer, fused kernels for
    the small networks here, after a one-off compilation (cached on disk by inductor for later runs). Random draws
    inside come from inductor's generator, seeded from torch's, so a compiled run is reproducible and resumable
    but does not repeat an eager run's numbers."""
    reward_normalisation: str = "cost"
    """How learned rewards are normalised before offline RL (``normalise.normalise_rewards``, applied by the caller
    that builds the reward source): ``"cost"`` ((r - max) / std over the dataset: every expected step costs, so
    reaching the goal beats loitering whatever offset the reward model chose), ``"standardise"`` ((r - mean) /
    std) or ``"none"``. True rewards are not normalised."""
    bf16_matmuls: bool = False
    """Run the networks' matmuls in bfloat16 under ``torch.autocast`` (CPUs with AMX, GPU tensor cores); network
    outputs, losses, targets, weights and optimiser state stay float32. About 3 significant digits per output."""
    target_actor: bool = added_field(False)
    """Draw the TD target's next action from a Polyak-averaged copy of the actor (rate ``tau``), as CODAC's
    reference code does, instead of the current actor; the penalty's sampled actions stay the current actor's
    (continuous actions only)."""

    def __post_init__(self):
        _check_positive(
            self,
            (
                "n_critics",
                "tau",
                "critic_lr",
                "actor_lr",
                "n_sampled_actions",
                "temperature",
                "lagrange_max",
                "lagrange_lr",
                "alpha_lr",
            ),
        )
        _check_range(self, "gamma", 0.0, 1.0)
        if self.reward_normalisation not in ("cost", "standardise", "none"):
            raise ValueError(
                f"reward_normalisation must be cost, standardise or none, got {self.reward_normalisation!r}"
            )
        if self.entropy_alpha is not None and not self.entropy_alpha >= 0:
            raise ValueError(f"entropy_alpha must be >= 0 or None, got {self.entropy_alpha}")
        if self.cql_weight < 0:
            raise ValueError(f"cql_weight must be >= 0, got {self.cql_weight}")
        if not self.hidden or min(self.hidden) <= 0:
            raise ValueError(f"hidden must be non-empty positive widths, got {self.hidden}")


@dataclass(frozen=True)
class CODACConfig(CQLConfig):
    """CODAC (Ma et al. 2021): conservative quantile critics; objective expectation, CVaR, or static CVaR."""

    layer_norm: bool = True
    """LayerNorm after each hidden layer of the critics (CODAC's default; the ``quick`` preset turns it off, with the
    backed-up fixed entropy, because at that budget the two together keep CODAC from learning Swimmer's task)."""
    backup_entropy: bool = True
    """Subtract ``alpha * log pi(a'|s')`` from the target quantiles, as CODAC does."""
    entropy_alpha: float | None = 0.2
    """Entropy temperature, fixed at 0.2 as in CODAC's risky-navigation runs (its ``--entropy false``); None tunes
    it from 1.0, which is slow enough that a backed-up ``-alpha log pi`` can outweigh rewards of order 1 per step."""
    n_quantiles: int = 32
    """Sampled fractions per state for the predicted quantiles and for the actor objective."""
    n_target_quantiles: int = 32
    """Sampled fractions per state for the target quantiles."""
    kappa: float = 1.0
    """Huber threshold of the quantile-Huber loss (Eq. 12)."""
    objective: Objective = "expectation"
    """``expectation`` (risk-neutral), ``cvar`` (CVaR_alpha distortion of the fractions; CODAC's risk-averse
    actor), or ``static_cvar`` (Lim & Malik 2022, Eq. 13: threshold-augmented state, D-RLHF)."""
    cvar_alpha: float = 0.1
    """Confidence level alpha of CVaR for the ``cvar`` and ``static_cvar`` objectives."""
    threshold_range: tuple[float, float] | None = None
    """Range of the static-CVaR threshold q; offline tuples carry q ~ U(range). None: derived from the data's
    discounted returns-to-go under 16 draws of the reward source's (sampled) rewards, widened by 10% on each
    side (``threshold_range_from_data``)."""
    n_threshold_candidates: int = 64
    """Grid size over ``threshold_range`` searched for the initial threshold at an episode's first step."""
    score_order: str = added_field("min_then_mean")
    """How twin critics enter the actor's score: ``"min_then_mean"`` (the min over critics at each fraction, then
    the mean: one quantile vector, which static CVaR needs) or ``"mean_then_min"`` (each critic's mean over the
    fractions, then the min, as CODAC's reference code; ``expectation`` and ``cvar`` only)."""

    def __post_init__(self):
        super().__post_init__()
        _check_positive(self, ("n_quantiles", "n_target_quantiles", "kappa", "n_threshold_candidates"))
        _check_range(self, "cvar_alpha", 0.0, 1.0)
        if self.objective not in ("expectation", "cvar", "static_cvar"):
            raise ValueError(f"objective must be expectation, cvar or static_cvar, got {self.objective!r}")
        if self.score_order not in ("min_then_mean", "mean_then_min"):
            raise ValueError(f"score_order must be min_then_mean or mean_then_min, got {self.score_order!r}")
        if self.score_order == "mean_then_min" and self.objective == "static_cvar":
            raise ValueError("score_order='mean_then_min' needs one quantile vector per action: not for static_cvar")
        if self.threshold_range is not None and not self.threshold_range[0] < self.threshold_range[1]:
            raise ValueError(f"threshold_range must be (low, high) with low < high, got {self.threshold_range}")


@dataclass(frozen=True)
class TrainConfig:
    """The offline training loop: budget, batch and checkpoints."""

    n_updates: int = 500_000
    """Gradient updates in total (budget by updates: the paper's 500 epochs of 1000)."""
    batch_size: int = 256
    """Transitions per update."""
    checkpoint_every: int = 10_000
    """Write a checkpoint (networks, optimisers, RNG states, step) every this many updates and at the end."""
    progress: bool = False
    """Show a tqdm progress bar."""
    device: str = added_field("cpu")
    """Where the offline learner trains: ``"cpu"``, ``"cuda"``, or ``"auto"`` (CUDA where torch sees a device,
    else the CPU). Another device rounds differently, so results are reproducible per device."""

    def __post_init__(self):
        _check_positive(self, ("n_updates", "batch_size", "checkpoint_every"))
        check_device(self.device, "train.device")


def _check_positive(config, names: tuple[str, ...]) -> None:
    for name in names:
        if not getattr(config, name) > 0:
            raise ValueError(f"{name} must be > 0, got {getattr(config, name)}")


def _check_range(config, name: str, low: float, high: float) -> None:
    value = getattr(config, name)
    if not low < value <= high:
        raise ValueError(f"{name} must be in ({low}, {high}], got {value}")
