"""Scalars tuned by gradient steps (SAC's entropy temperature, the bounded CQL Lagrange multiplier) or held fixed."""

from __future__ import annotations

import math

import torch

from .losses import entropy_temperature_loss, lagrange_multiplier_loss


class _LogScalar:
    def __init__(self, initial: float, lr: float, device: str | torch.device = "cpu", shape: tuple[int, ...] = ()):
        # shape (S,): one independent value per seed of a population (Adam is elementwise, so each moves as alone)
        self.log_value = torch.full(shape, math.log(initial), device=device, requires_grad=True)
        self.optimizer = torch.optim.Adam([self.log_value], lr=lr, fused=True)

    @property
    def value(self) -> torch.Tensor:
        return self.log_value.detach().exp()

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()

    def state_dict(self) -> dict:
        return {"log_value": self.log_value.detach().clone(), "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.log_value.copy_(state["log_value"])
        self.optimizer.load_state_dict(state["optimizer"])


class EntropyTemperature(_LogScalar):
    """SAC's alpha, tuned so that the policy entropy approaches ``target_entropy`` (default -act_dim)."""

    def __init__(
        self,
        target_entropy: float,
        lr: float,
        initial: float = 1.0,
        device: str | torch.device = "cpu",
        shape: tuple[int, ...] = (),
    ):
        super().__init__(initial, lr, device, shape)
        self.target_entropy = target_entropy

    def update(self, log_prob: torch.Tensor) -> None:
        self._step(entropy_temperature_loss(self.log_value, log_prob, self.target_entropy))


class FixedTemperature:
    """A constant entropy temperature (``entropy_alpha`` set): CODAC's risky-navigation runs fix alpha = 0.2."""

    def __init__(self, value: float, device: str | torch.device = "cpu"):
        self._value = torch.tensor(float(value), device=device)

    @property
    def value(self) -> torch.Tensor:
        return self._value

    def update(self, log_prob: torch.Tensor) -> None:
        pass

    def state_dict(self) -> dict:
        return {"value": self._value.clone()}

    def load_state_dict(self, state: dict) -> None:
        self._value.copy_(state["value"])


class LagrangeMultiplier(_LogScalar):
    """Dual variable of the conservative penalty, kept in ``(0, maximum]``.

    ``update`` takes the weighted gap ``cql_weight * gap`` and raises the multiplier while it exceeds the
    threshold, as CQL's and CODAC's reference code compare ``min_q_weight * gap`` with ``target_action_gap``
    (CORL's ``cql.py`` compares the raw gap instead; with weight 10 and threshold 10 the two differ tenfold).

    After each dual step the log-multiplier is projected onto ``<= log(maximum)``. CORL instead clamps
    ``exp(log_alpha)`` in the forward pass, which zeroes the gradient at the bound so the multiplier can never
    come back down; projection keeps it bounded and responsive.
    """

    def __init__(
        self,
        threshold: float,
        lr: float,
        maximum: float,
        initial: float = 1.0,
        device: str | torch.device = "cpu",
        shape: tuple[int, ...] = (),
    ):
        super().__init__(min(initial, maximum), lr, device, shape)
        self.threshold, self.log_maximum = threshold, math.log(maximum)

    def update(self, penalty: torch.Tensor) -> None:
        self._step(lagrange_multiplier_loss(self.log_value, penalty, self.threshold))
        with torch.no_grad():
            self.log_value.clamp_(max=self.log_maximum)
